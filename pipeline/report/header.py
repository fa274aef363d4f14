"""The report's title and header: robot, dataset, protocol, versions, time per stage; what this profile
scaled from the paper's protocol; how L is chosen."""

from __future__ import annotations

import functools

import pandas as pd

from pipeline.engine import kernels
from pipeline.learning import paper_results
from pipeline.learning.families import FAMILIES, RF_TREES
from pipeline.learning.names import model_name
from pipeline.report import convergence
from pipeline.report.common import Render, Study, engine_rule
from pipeline.report.prose import prose
from pipeline.studies import statistics


def _scaled(resolved: dict) -> list[str]:
    """What this profile changed from the paper's protocol."""
    ours = {
        k: functools.reduce(lambda d, part: d[part], k.split("."), resolved) for k in paper_results.PROTOCOL
    }
    out = [
        f"`{k}` = {v} (paper: {paper_results.PROTOCOL[k]})"
        for k, v in ours.items()
        if v != paper_results.PROTOCOL[k]
    ]
    out += [
        f"`train.max_samples.{f}` = {n} training rows (paper: all)"
        for f, n in resolved["train"]["max_samples"].items()
    ]
    table_three = {f.name: model_name(f.name, None, "paper") for f in FAMILIES.values() if f.table == "nets"}
    table_three = {f: m for f, m in table_three.items() if m in paper_results.COMPARISON_NETS}
    left_out = [m for f, m in table_three.items() if f not in resolved["train"]["nets"]]
    if left_out:
        out.append(
            f"`train.nets` leaves out {', '.join(left_out)} (paper: {', '.join(table_three.values())})"
        )
    table_one = sorted(int(name.removeprefix("MLP")) for name in paper_results.ARCHITECTURES)
    if resolved["train"]["paper_architectures"] != table_one:
        out.append(
            f"`train.paper_architectures` = {resolved['train']['paper_architectures']} (paper: its Table 1's {table_one})"
        )
    return out + [
        f"random forests grow {RF_TREES} trees (auto-sklearn's final forest, which the paper used: 512)"
    ]


def _repeats(t: dict) -> str:
    """How the repeats differ, and so what pairs them."""
    rowwise = sorted(f.short for f in FAMILIES.values() if not f.seeded)
    return (
        f"{t['repeats']} per (model, L), paired: repeat i of every model and L has seed i and fits on the same rows, "
        f"{t['subsample']:.0%} of the training split drawn without replacement with seed i (then train.max_samples' cap), "
        f"so that the models which ignore the seed ({', '.join(rowwise)}) vary between repeats too"
    )


def _mlp_protocol(resolved: dict, runs: pd.DataFrame) -> str:
    """How the MLPs were trained, and what the stopping rule left them."""
    s, t = resolved["search"], resolved["train"]
    mlp = runs[statistics.in_table(runs, "mlp")]
    ran = (
        f"; they ran a median {mlp.n_iter.median():,.0f} epochs ({mlp.n_iter.min():,.0f} to {mlp.n_iter.max():,.0f}), {mlp.capped.mean():.0%} of them to the cap"
        if len(mlp)
        else ""
    )
    batch = (
        f"mini-batches of {t['mlp_batch_size']}"
        if t["mlp_batch_size"]
        else "each configuration's own mini-batch (auto-sklearn's min(200, rows))"
    )
    return (
        f"the PyTorch engine (`pipeline.learning.training.train_module`, one thread per worker): each scikit-learn configuration's layers, widths, activation, "
        f"L2 penalty (alpha) and learning rate, {batch}, scikit-learn's initialisation; {engine_rule(t)}{ran}. Its own early_stopping key is replaced by that rule. "
        f"Search trials: scikit-learn's MLPClassifier, up to {s['mlp_max_epochs']} epochs, patience {s['mlp_patience']} epochs (auto-sklearn: 512 and 32)."
    )


def _net_protocol(resolved: dict, torch_version: str) -> str:
    t = resolved["train"]
    rows = (
        ", ".join(f"{n} {t['max_samples'][n]:,}" for n in t["nets"] if n in t["max_samples"])
        or "the whole training split"
    )
    return (
        f"PyTorch {torch_version}, {engine_rule(t)}, learning rate {t['net_learning_rate']}, mini-batches of {t['net_batch_size']}, one thread per worker; "
        f"at L {t['net_L']}; training rows: {rows}; networks and frequency modes: "
        + ", ".join(f"{n} {'/'.join(m)}" for n, m in t["nets"].items())
    )


def _machine(m: dict | None) -> str:
    """The timing stage's machine: CPU, cores, threads timed and the versions of every library timed."""
    if m is None:
        return "not recorded (a timing stage built before it named its machine)"
    return f"{m['cpu']} ({m['cores']} cores; every checker timed on {m['threads']} thread); " + ", ".join(
        f"{k} {v}" for k, v in m["versions"].items()
    )


def _search(s: dict) -> str:
    """The search's protocol: backend, trials per (family, L), safety net, rows, and each family's L."""
    trials = f"{s['n_trials']} trials" + (
        f" ({', '.join(f'{f} {n}' for f, n in s['family_trials'].items())})" if s["family_trials"] else ""
    )
    net = (
        "no wall-clock safety net"
        if s["walltime_s"] is None
        else f"wall-clock safety net {s['walltime_s']} s"
    )
    return (
        f"backend {s['backend']}, {trials} per (family, L), {net}, on {s['max_samples']:,} training rows; "
        + ", ".join(f"{f} at L {g}" for f, g in s["families"].items())
    )


def _header(study: Study) -> dict:
    """The header's list, by label: robot, sampling, dataset, protocol, versions, machine, compute time."""
    manifest, resolved = study.manifest, study.ctx.resolved
    counts = manifest["counts"]
    return {
        "robot": f"{manifest['robot']} ({len(manifest['joints'])} configuration joints; precise model: visual geometry, {manifest['triangles']['precise']:,} triangles, "
        f"{manifest['primitives']['precise']} primitives; simplified model: {manifest['simplified_model']}, {manifest['triangles']['simplified']:,} triangles, {manifest['primitives']['simplified']} primitives)",
        "sampling ranges [rad]": ", ".join(
            f"{j} [{lo:.3f}, {hi:.3f}]" for j, (lo, hi) in manifest["sampling_ranges"].items()
        ),
        "joints left out": "; ".join(f"{j} ({why})" for j, why in manifest.get("idle_joints", {}).items())
        or "none (every joint changes labels)",
        "profile": resolved["profile"],
        "dataset": ", ".join(f"{s} {c['collision'] + c['free']:,}" for s, c in counts.items())
        + f" (balanced 1:1; raw collision rate {manifest['raw_collision_rate']['precise']:.3f})",
        "L grid (train)": resolved["encode"]["L"],
        "search": _search(resolved["search"]),
        "repeats": _repeats(resolved["train"]),
        "MLP training": _mlp_protocol(resolved, study.runs),
        "network training": _net_protocol(
            resolved, study.stages["train"]["packages"].get("torch", "not installed")
        ),
        "package versions": ", ".join(f"{k} {v}" for k, v in manifest["versions"].items()),
        "kernel and thread pins": ", ".join(
            f"{k}={study.stages['train']['packages'].get(k, 'unpinned')}" for k in kernels.PINS
        ),
        "timed on": _machine(study.stages["timing"]["summary"].get("machine")),
        "compute time per stage [s]": ", ".join(f"{s} {st['seconds']:.0f}" for s, st in study.stages.items()),
    }


def section(study: Study) -> Render:
    """From the manifest, the resolved params, train's runs, the incumbents and each stage's stage.json:
    the report's title and header (Markdown only: protocol, scaling, how L is chosen; no table or figure)."""
    header = _header(study)
    scaled = _scaled(study.ctx.resolved)
    converged = convergence.headline(
        pd.read_csv(study.ctx.input("sensitivity", "sensitivity")),
        pd.read_csv(study.ctx.input("sensitivity", "verdicts")),
        study.ctx.resolved["sensitivity"]["factor"],
    )
    walltime_hit = [f"{i['family']} at L = {i['L']}" for i in study.incumbents if i["ended_by"] == "walltime"]

    values = {
        "citation": paper_results.CITATION,
        "converged": converged,
        "header": header,
        "scaled": scaled,
        "walltime_hit": walltime_hit,
    }
    # the robots study's report, linked from <results>/ or from <results>/report/
    return lambda prefix: prose(
        "header", **values, robots="robots/report.md" if prefix else "../robots/report.md"
    )
