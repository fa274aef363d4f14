"""report: report.md with the paper's tables beside ours, each table as CSV and LaTeX, figures as PNG.

Writes into its folder: report.md, architectures / comparison-mlp / comparison-other / safety / search
(.csv, .tex), summary.csv (mean/std per model and L), accuracy-mlp.png, accuracy-other.png, safety.png;
and <results>/report.md, the same text with links into report/.
"""

from __future__ import annotations

import json
import os

import pandas as pd

from pipeline import paper_results, report
from pipeline.runner import STAGE_FILE, Context

NAME = "report"
PARAMS = ("report",)
DEPS = ("generate", "encode", "search", "train")
CODE = (report, paper_results)


def _scaled(resolved: dict) -> list[str]:
    """What this profile changed from the paper's protocol."""
    ours = {
        "generate.n_train": resolved["generate"]["n_train"],
        "encode.L": resolved["encode"]["L"],
        "search.walltime_s": resolved["search"]["walltime_s"],
        "search.max_samples": resolved["search"]["max_samples"],
        "train.repeats": resolved["train"]["repeats"],
        "train.mlp_max_epochs": resolved["train"]["mlp_max_epochs"],
    }
    out = [f"`{k}` = {v} (paper: {paper_results.PROTOCOL[k]})" for k, v in ours.items() if v != paper_results.PROTOCOL[k]]
    out += [f"`train.max_samples.{f}` = {n} training rows (paper: all)" for f, n in resolved["train"]["max_samples"].items()]
    return out


def run(ctx: Context) -> dict:
    out, ins, resolved = ctx.out, ctx.inputs, ctx.resolved
    manifest = json.loads((ins["generate"] / "manifest.json").read_text())
    incumbents = json.loads((ins["search"] / "incumbents.json").read_text())
    runs = pd.read_csv(ins["train"] / "runs.csv")
    seconds = {s: json.loads((ins[s] / STAGE_FILE).read_text())["seconds"] for s in DEPS}

    summary = report.summarise(runs)
    summary.to_csv(out / "summary.csv", index=False)
    cmp = report.compare(runs, ctx.params.report.alpha)
    mlp_models = cmp[cmp.family == "mlp"].model.tolist()
    other_models = cmp[cmp.family != "mlp"].model.tolist()
    sim = manifest["simplified_vs_precise"]["dataset"]

    md = {}
    md["architectures"] = report.write_table(report.architecture_table(incumbents), out, "architectures", "MLP found per search L (ours), beside the paper's Table 1")
    md["comparison-mlp"] = report.write_table(report.comparison_table(cmp, ("mlp",), paper_results.COMPARISON_MLP), out, "comparison-mlp", "Best mean accuracy without and with positional encoding, MLPs")
    md["comparison-other"] = report.write_table(report.comparison_table(cmp, tuple(f for f in cmp.family.unique() if f != "mlp"), paper_results.COMPARISON_OTHER), out, "comparison-other", "Best mean accuracy without and with positional encoding, classical classifiers")
    best = cmp.sort_values("acc_best", ascending=False).head(6)
    safety = pd.DataFrame(
        [{"model": r.model, "L": r.best_L, "accuracy": round(r.acc_best, 4), "false-negative rate": round(r.fnr_with, 4), "false-positive rate": round(r.fpr_with, 4)} for r in best.itertuples()]
        + [{"model": "FCL simplified model", "L": "-", "accuracy": round(sim["accuracy"], 4), "false-negative rate": round(sim["false_negative_rate"], 4), "false-positive rate": round(sim["false_positive_rate"], 4)},
           {"model": "FCL simplified model (paper)", "L": "-", "accuracy": paper_results.SIMPLIFIED_FCL_ACCURACY, "false-negative rate": "", "false-positive rate": ""}]
    ).set_index("model")
    md["safety"] = report.write_table(safety, out, "safety", "Best models by accuracy with their false-negative rates")
    search = pd.DataFrame([{"search": f"{i['family']} at L = {i['L']}", "backend": i["backend"], "validation accuracy": round(i["val_accuracy"], 4), "trials": i["n_trials"], "seconds": round(i["seconds"], 1)} for i in incumbents]).set_index("search")
    md["search"] = report.write_table(search, out, "search", "Hyperparameter searches")
    if mlp_models:
        report.plot_accuracy(summary, mlp_models, out / "accuracy-mlp.png", "MLP architectures: mean test accuracy vs L")
    if other_models:
        report.plot_accuracy(summary, other_models, out / "accuracy-other.png", "Classical classifiers: mean test accuracy vs L")
    report.plot_safety(cmp, sim, out / "safety.png")

    counts = manifest["counts"]
    header = {
        "robot": f"{manifest['robot']} ({len(manifest['joints'])} configuration joints; precise model {manifest['triangles']['precise']:,} triangles, simplified {manifest['triangles']['simplified']:,})",
        "profile": resolved["profile"],
        "dataset": ", ".join(f"{s} {c['collision'] + c['free']:,}" for s, c in counts.items()) + f" (balanced 1:1; raw collision rate {manifest['raw_collision_rate']['precise']:.3f})",
        "L grid (train)": resolved["encode"]["L"],
        "search": f"backend {resolved['search']['backend']}, {resolved['search']['walltime_s']} s and/or {resolved['search']['n_trials']} trials per (family, L), on {resolved['search']['max_samples']:,} training rows; " + ", ".join(f"{f} at L {g}" for f, g in resolved["search"]["families"].items()),
        "repeats": resolved["train"]["repeats"],
        "compute time per stage [s]": ", ".join(f"{s} {t:.0f}" for s, t in seconds.items()),
    }

    def render(prefix: str) -> str:
        lines = ["# Positional encoding for learned self-collision checking: results", ""]
        lines += [f"Generated by `python -m pipeline run` from this pipeline's own runs. Rows marked *(paper)* are transcribed from {paper_results.CITATION}.", ""]
        lines += [f"- **{k}**: {v}" for k, v in header.items()]
        scaled = _scaled(resolved)
        if scaled:
            lines += ["", "Scaled from the paper's protocol: " + "; ".join(scaled) + "."]
        lines += ["", "## MLP architectures per search L (paper Table 1)", "", md["architectures"]]
        lines += ["", "## MLPs with and without positional encoding (paper Table 2)", "", md["comparison-mlp"]]
        if mlp_models:
            lines += ["", f"![MLP accuracy vs L]({prefix}accuracy-mlp.png)"]
        lines += ["", "## Classical classifiers with and without positional encoding (paper Table 4)", "", md["comparison-other"]]
        if other_models:
            lines += ["", f"![Classical accuracy vs L]({prefix}accuracy-other.png)"]
        lines += ["", "## False negatives of the best models", "", "A false negative is a collision predicted free, the dangerous error for a planner.", "", md["safety"], "", f"![accuracy vs false negatives]({prefix}safety.png)"]
        lines += ["", "## Searches", "", md["search"], ""]
        return "\n".join(lines)

    (out / "report.md").write_text(render(""))
    top = ins["generate"].parent / "report.md"  # <results>/report.md, links into report/
    tmp = top.with_name(f".report.md.{os.getpid()}.tmp")
    tmp.write_text(render("report/"))
    os.replace(tmp, top)
    return {"models": len(cmp), "best": cmp.sort_values("acc_best").iloc[-1].model}
