"""The report's title and short header (robot, rows, L grid, repeats, selection, the run's time,
convergence) and its closing Protocol section: search, training rules, versions, pins, time per stage,
what this profile scaled from the paper's protocol, how L is chosen."""

from __future__ import annotations

import functools
import os

import pandas as pd

from pipeline.engine import kernels
from pipeline.engine.declarations import PROJECT_ROOT
from pipeline.learning import paper_results
from pipeline.learning.families import FAMILIES, RF_TREES
from pipeline.learning.names import model_name
from pipeline.report import convergence
from pipeline.report.common import Render, Study
from pipeline.report.prose import prose
from pipeline.studies import statistics


def _scaled(resolved: dict) -> list[str]:
    """What this profile changed from the paper's protocol (templates/scaled_items.md, one item a line)."""
    protocol = paper_results.PROTOCOL
    ours = {  # a key a profile leaves out (the scale profile's search.families.mlp) is "none"
        k: functools.reduce(lambda d, part: d.get(part, "none"), k.split("."), resolved) for k in protocol
    }
    table_three = {f.name: model_name(f.name, None, "paper") for f in FAMILIES.values() if f.table == "nets"}
    table_three = {f: m for f, m in table_three.items() if m in paper_results.COMPARISON_NETS}
    values = {
        "protocol": protocol,
        "changed": {
            k: v
            for k, v in ours.items()
            if v != protocol[k] and not (v is None and str(protocol[k]).startswith("none"))
        },
        "max_samples": resolved["train"]["max_samples"],
        "repeats_of": resolved["train"]["repeats_of"],
        "nets_left_out": [m for f, m in table_three.items() if f not in resolved["train"]["nets"]],
        "table_three": list(table_three.values()),
        "unsearched": [f for f in paper_results.COMPARISON_OTHER if f not in resolved["search"]["families"]],
        "table_four": list(paper_results.COMPARISON_OTHER),
        "paper_architectures": resolved["train"]["paper_architectures"],
        "table_one": sorted(a["L"] for a in paper_results.ARCHITECTURES.values()),  # each one's search L
        "no_pool": not resolved["export"]["pool"]["rows"]
        and resolved["generate"]["n_train"] < protocol["generate.n_train"],
        "rf_trees": RF_TREES if "random_forest" in resolved["search"]["families"] else None,
    }
    return [line for line in prose("scaled_items", **values) if line]


def _fit_costs(study: Study) -> dict[str, tuple[int, float]]:
    """Fits and their core-seconds, per stage whose work is fits kept as units (train, sensitivity,
    samplesize): a resumed stage's wall time is its last run's, its fits' own times are its whole cost."""
    ctx = study.ctx
    frames = {
        "train": [study.runs],
        "sensitivity": [pd.read_csv(ctx.input("sensitivity", "runs"))],
        "samplesize": [pd.read_csv(ctx.input("samplesize", name)) for name in ("runs", "scale")],
    }
    return {
        stage: (sum(len(f) for f in parts), sum(f.fit_seconds.sum() for f in parts if "fit_seconds" in f))
        for stage, parts in frames.items()
    }


def _header(study: Study) -> list[str]:
    """The header's list (templates/header_items.md), one item a line: robot, sampling, dataset, protocol,
    versions, machine, compute time."""
    resolved, packages = study.ctx.resolved, study.stages["train"]["packages"]
    mlp = study.runs[statistics.in_table(study.runs, "mlp")]
    values = {
        "manifest": study.manifest,
        "resolved": resolved,
        "idle": study.manifest.get("idle_joints", {}),
        "rowwise": sorted(f.short for f in FAMILIES.values() if not f.seeded),
        "mlp": None
        if mlp.empty
        else {
            "median": mlp.n_iter.median(),
            "min": mlp.n_iter.min(),
            "max": mlp.n_iter.max(),
            "capped": mlp.capped.mean(),
        },
        "torch": packages.get("torch", "not installed"),
        "pins": {k: packages.get(k, "unpinned") for k in kernels.PINS},
        "machine": study.stages["timing"]["summary"].get("machine"),
        "stages": study.stages,
        "fits": _fit_costs(study),
    }
    return [line for line in prose("header_items", **values) if line]


def _robots_link(study: Study, prefix: str) -> str:
    """The robots study's report (`make robots`: results/robots/), linked from <root>/ or from <root>/report/,
    <root> being results/ or a profile's results/<profile>/ (its units live in <root>/.units/<stage>/)."""
    robots = PROJECT_ROOT / "results" / "robots"
    root = study.ctx.units.resolve().parents[1]
    return os.path.relpath(robots, root if prefix else root / "report")


def section(study: Study) -> Render:
    """From the manifest, the resolved params and each stage's stage.json: the report's title and the few
    facts a reader needs to trust its numbers (robot, rows, L grid, repeats, selection, the run's time,
    convergence); the rest is the Protocol section's (`protocol`)."""
    converged = convergence.headline(
        pd.read_csv(study.ctx.input("sensitivity", "sensitivity")),
        pd.read_csv(study.ctx.input("sensitivity", "verdicts")),
        study.ctx.resolved["sensitivity"]["factor"],
    )
    values = {
        "citation": paper_results.CITATION,
        "converged": converged,
        "manifest": study.manifest,
        "resolved": study.ctx.resolved,
        "minutes": sum(st["seconds"] for st in study.stages.values()) / 60,
        "machine": study.stages["timing"]["summary"].get("machine"),
    }
    return lambda prefix: prose("header", **values)


def protocol(study: Study) -> Render:
    """The report's last section: the whole protocol (search, training rules, versions, pins, the machine,
    every stage's time), what this profile scaled from the paper's, how L is chosen, the robots study."""
    walltime_hit = [f"{i['family']} at L = {i['L']}" for i in study.incumbents if i["ended_by"] == "walltime"]
    values = {
        "header": _header(study),
        "scaled": _scaled(study.ctx.resolved),
        "walltime_hit": walltime_hit,
        "key": study.ctx.part.get("key"),  # None for a report stage called outside the runner
    }
    return lambda prefix: prose("protocol", **values, robots=_robots_link(study, prefix))
