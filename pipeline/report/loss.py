"""Loss curves (paper: Training performance, Fig. loss_curves): the 2D study's network and the robot's
PT-MLP, raw against encoded."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np

from pipeline.learning import names
from pipeline.learning.families import FAMILIES
from pipeline.report.common import Render, Study
from pipeline.report.prose import prose


def loss_sentence(curves: dict[str, np.ndarray]) -> str:
    """Final-epoch loss and its spread over repeats per input of one loss-curve panel."""
    return "; ".join(
        f"{k}: final loss {c[:, -1].mean():.4f} (std over {c.shape[0]} runs {c[:, -1].std():.4f})"
        for k, c in curves.items()
    )


def plot_loss_curves(panels: list[tuple[str, dict[str, np.ndarray]]], path) -> None:
    """One panel per study: mean +/- std training loss per epoch over repeats, one curve per input
    (the paper's Fig. loss_curves). Each curve array is (repeats, epochs)."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4), squeeze=False)
    for ax, (title, curves) in zip(axes[0], panels):
        for (label, c), colour in zip(curves.items(), ("tab:red", "tab:green")):
            epochs = np.arange(1, c.shape[1] + 1)
            m, s = c.mean(axis=0), c.std(axis=0)
            ax.plot(epochs, m, color=colour, label=f"{label} ({c.shape[0]} runs)")
            ax.fill_between(epochs, m - s, m + s, color=colour, alpha=0.25)
        ax.set_title(title)
        ax.set_xlabel("epoch")
        ax.set_ylabel("training cross-entropy (log scale)")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _robot_panel(study: Study) -> tuple[str, dict[str, np.ndarray]] | None:
    """The robot's panel from train's curves: PT-MLP (fixed frequencies) at L = 0 and report.loss_L."""
    t, L = study.ctx.params.train, study.ctx.params.report.loss_L
    net = next((n for n, modes in t.nets.items() if FAMILIES[n].table_1 and "fixed" in modes), None)
    if net is None:
        return None
    model = names.model_name(net, t.net_mlp)
    runs = {
        label: [study.curves[names.run_key(model, l, r)]["loss"] for r in range(t.repeats)]
        for label, l in (("raw (L = 0)", 0), (f"encoded (L = {L})", L))
    }
    # each run stops when it converges: the epochs every one ran
    epochs = min(len(c) for rs in runs.values() for c in rs)
    return f"Robot (6D): {model}, raw against L = {L}, first {epochs} epochs", {
        label: np.array([c[:epochs] for c in rs]) for label, rs in runs.items()
    }


def section(study: Study) -> Render:
    """From the synthetic stage's field and curves and train's curves: figure loss (2D and robot panels,
    raw against encoded) and the section with each panel's final losses."""
    ctx = study.ctx
    syn = ctx.params.synthetic
    field = json.loads(ctx.input("synthetic", "field").read_text())
    curves = json.loads(ctx.input("synthetic", "curves").read_text())
    panels = [
        (
            f"2D synthetic: {field['net']}, raw against L = {syn.L}",
            {
                label: np.array([curves[f"{k}-r{r}"] for r in range(syn.repeats)])
                for label, k in (("raw (L = 0)", "raw"), (f"encoded (L = {syn.L})", "encoded"))
            },
        )
    ]
    robot = _robot_panel(study)
    panels += [robot] if robot else []
    plot_loss_curves(panels, study.figure("loss"))

    values = {"panels": [(title, loss_sentence(c)) for title, c in panels], "robot": robot is not None}
    return lambda prefix: prose("loss", **values, prefix=prefix)
