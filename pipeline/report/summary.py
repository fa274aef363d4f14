"""results/README.md: one table of the paper's claims with the committed reports' answers side by side
(the default profile's, the scale profile's at the paper's 1M rows, the study across robots), each column
labelled with its report, its rows and whether it is fresh for this code. It reads the reports' own
tables (findings.csv, gains.csv) and restates no number by hand; not a stage: `make reproduce`,
`make scale` and `make robots` write it after their runs (`python -m pipeline summary`)."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from pipeline.engine import runner
from pipeline.engine.atomic import write_text
from pipeline.engine.config import load_params
from pipeline.engine.errors import PipelineError
from pipeline.report import findings
from pipeline.report.prose import prose

KEY = re.compile(r"^\*\*Report key\*\*: `([0-9a-f]+)`", re.M)
MLP_CLAIM = 0  # the findings' row the robots study answers: its models are the paper's MLP3 and XGBoost


def freshness(report: Path, params_file: Path, profile: str) -> str:
    """'fresh' when the report key in `report` is the key this code and `params_file`'s `profile` give its
    report stage, else 'stale' with the reason."""
    if not report.is_file():
        return "not built"
    found = KEY.search(report.read_text())
    if found is None:
        return "stale: its report records no key (built before reports did)"
    try:
        params, resolved = load_params(params_file, profile)
    except PipelineError as exc:  # a params file without that profile: say so, the other columns stand
        return f"unknown ({exc})"
    expected = runner.stage_parts(resolved, params)["report"]["key"]
    return "fresh" if found.group(1) == expected else "stale: params, code, versions or pins changed since"


def _rows(report: Path) -> str:
    """The training rows its header states (**rows**, or **dataset** in a report from before the findings)."""
    text = report.read_text() if report.is_file() else ""
    found = re.search(r"\*\*(?:rows|dataset)\*\*: train (\d[\d,]*\d)", text)
    return f"{found.group(1)} training rows" if found else "rows not stated"


def robots_answer(gains: Path) -> tuple[str, str, int] | None:
    """(ours, verdict, robots) of the MLP claim across robots: MLP3 (paper)'s Holm-corrected test per robot against
    the paper's sign (findings.VERDICT_RULE, each robot a model)."""
    if not gains.is_file():
        return None
    g = pd.read_csv(gains)
    mlp = g[g.model == "MLP3 (paper)"]
    up = int((mlp.significant & (mlp["gain [points]"] > 0)).sum())
    down = int((mlp.significant & (mlp["gain [points]"] < 0)).sum())
    lost = mlp.robot[mlp.significant & (mlp["gain [points]"] < 0)]
    ours = f"MLP3 (paper): gain on {up} of {len(mlp)} robots, loss on {down}" + (
        f" ({', '.join(lost)})" if down else ""
    )
    return ours, findings.verdict_word(up, down, len(mlp), False), len(mlp)


def write(root: Path, params_file: Path) -> Path:
    """results/README.md from the default and scale reports' findings.csv and the robots' gains.csv."""
    if not root.is_dir():
        raise PipelineError(f"--root {root}: no results folder there (make reproduce writes results/)")
    reports = {"default": root / "report.md", "scale": root / "scale" / "report.md"}
    columns = []
    table = None
    for profile, report in reports.items():
        csv = report.parent / "report" / "findings.csv"
        label = f"[{profile}]({report.relative_to(root)}) ({_rows(report)}; {freshness(report, params_file, profile)})"
        if not csv.is_file():
            columns.append((label, None))
            continue
        f = pd.read_csv(csv, index_col="claim")
        table = f[["paper"]].copy() if table is None else table
        columns.append((label, f))
    if table is None:
        table = pd.DataFrame(columns=["paper"])
    for label, f in columns:
        table[label] = (
            "-" if f is None else (f.ours + " **" + f.verdict + "**").reindex(table.index).fillna("-")
        )
    robots = robots_answer(root / "robots" / "gains.csv")
    if robots is not None and len(table):
        label = (
            f"[across robots](robots/report.md) ({robots[2]} robots; not tracked: `make robots` rebuilds it)"
        )
        table[label] = "-"
        table.iloc[MLP_CLAIM, -1] = f"{robots[0]} **{robots[1]}**"
    out = root / "README.md"
    missing = [label.split("]")[0].lstrip("[") for label, f in columns if f is None]
    write_text(
        out,
        "\n".join(prose("summary", table=table.to_markdown(), rule=findings.VERDICT_RULE, missing=missing)),
    )
    return out
