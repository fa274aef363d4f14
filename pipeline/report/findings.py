"""The report's first section: the paper's claims (its abstract and conclusions), one row each, the
paper's number beside ours and a verdict word computed by one rule (VERDICT_RULE), all read from the
tables the report's other sections wrote into its folder; then what this study adds. findings.csv keeps
the table, so that `python -m pipeline summary` joins the reports' answers without restating a number."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.learning import paper_results as paper
from pipeline.report import timing as decision
from pipeline.report.common import Render, Study
from pipeline.report.navigation import anchor
from pipeline.report.prose import prose
from pipeline.report.two_reports import NUMBER, read_table, verdicts
from pipeline.studies import statistics

HOLDS, SMALLER, NOT_FOUND, OPPOSITE, UNMEASURED = (
    "holds",
    "holds, smaller",
    "not found",
    "opposite",
    "not measured in this profile",
)
VERDICT_RULE = (
    "A gain claim holds for a model when our corrected test (Holm within its table) is significant in the "
    "paper's direction; the claim *holds* when it does so for every model the paper measured, *holds, "
    "smaller* when it does but our 95 % interval lies wholly on the near side of the paper's number for "
    "one of them, *partly (k of n)* when it holds for some models, *opposite* when none agrees and one "
    "goes significantly the other way, *not found* otherwise. A speed or spread claim holds when its "
    "95 % interval lies on the paper's side of 1 (or of no difference), smaller when it also lies wholly "
    "short of the paper's figure."
)


@dataclass(frozen=True)
class Claim:
    """One row: the claim in words, the paper's figure, ours (with its interval and the rows behind it),
    the verdict and the section that holds the evidence (its Markdown anchor)."""

    claim: str
    paper: str
    ours: str
    verdict: str
    section: str


def verdict_word(agree: int, against: int, n: int, short: bool) -> str:
    """VERDICT_RULE over n models: `agree` significant in the paper's direction, `against` the other way,
    `short` whether an agreeing interval lies wholly short of the paper's number."""
    if n == 0:
        return UNMEASURED
    if agree == n:
        return SMALLER if short else HOLDS
    if agree:
        return f"partly ({agree} of {n})"
    return OPPOSITE if against else NOT_FOUND


def gain_claim(table: pd.DataFrame, name: str, models: list[str] | None = None) -> tuple[str, str, str]:
    """(paper's gains, ours, verdict) of a with/without table as the report writes it: every column with a
    paper gain (or `models`' columns), each compared with the paper's sign by its Holm-corrected test."""
    if table.empty:
        return "-", "-", UNMEASURED
    words = {col: w for (col, _), w in verdicts(name, table).items()}
    cols = [c for c in table.columns if (models is None or c in models)]
    cols = [c for c in cols if table.at["gain [points] (paper)", c] not in ("", "nan")]
    agree = against = 0
    short = False
    ours, theirs = [], []
    for c in cols:
        p_gain = float(table.at["gain [points] (paper)", c])
        ci = NUMBER.findall(table.at["gain 95% CI [points] (paired t)", c])  # "n/a" with 1 repeat
        low, high = (float(x) for x in ci) if len(ci) == 2 else (np.nan, np.nan)
        expected = "up" if p_gain > 0 else "down"
        agree += words[c] == expected
        against += words[c] not in (expected, "n.s.")
        short |= words[c] == expected and (high < p_gain if p_gain > 0 else low > p_gain)
        interval = f" [{low:+.2f}, {high:+.2f}]" if len(ci) == 2 else ""
        ours.append(f"{c} {float(table.at['gain [points]', c]):+.2f}{interval} {words[c]}")
        theirs.append(f"{c} {p_gain:+.2f}")
    return "; ".join(theirs) or "-", "; ".join(ours) or "-", verdict_word(agree, against, len(cols), short)


def _ratio_word(low: float, high: float, target: float) -> str:
    """A speed claim: our ratio's interval against 1 and against the paper's figure `target`."""
    if low > 1:
        return SMALLER if high < target else HOLDS
    return OPPOSITE if high < 1 else NOT_FOUND


def _single(row: pd.Series) -> tuple[float, float]:
    """A timing row's mean single-call time and its 95 % half-width [µs]."""
    return float(row["single call [µs]"]), float(str(row["95% interval [µs]"]).lstrip("± "))


def timing_claims(timing: pd.DataFrame) -> list[tuple[str, str, str, str]]:
    """(claim, paper, ours, verdict) of the paper's four timing claims, from the report's timing table:
    its fastest learned model (single call) against FCL on the precise and the simplified model."""
    models = timing[timing.kind == "model"]
    if models.empty or "FCL precise" not in timing.index:
        return []
    fast = models.loc[pd.to_numeric(models["single call [µs]"]).idxmin()]  # the table's cells are text
    m, hm = _single(fast)
    f, hf = _single(timing.loc["FCL precise"])
    speed = (f - hf) / (m + hm), f / m, (f + hf) / (m - hm)
    batched = float(fast["batched [µs/config]"])
    batch = (m - hm) / batched, m / batched, (m + hm) / batched
    out = [
        (
            "A learned checker answers one configuration faster than FCL on the precise model",
            f"{paper.TIMING['mlp9_vs_fcl_precise']}x (MLP9)",
            f"{speed[1]:.0f}x [{speed[0]:.0f}, {speed[2]:.0f}] ({fast.name})",
            _ratio_word(speed[0], speed[2], paper.TIMING["mlp9_vs_fcl_precise"]),
        ),
        (
            "Batches of 100 cut its time per configuration",
            f"{paper.TIMING['batch100_speedup']}x",
            f"{batch[1]:.1f}x [{batch[0]:.1f}, {batch[2]:.1f}] ({fast.name})",
            _ratio_word(batch[0], batch[2], paper.TIMING["batch100_speedup"]),
        ),
    ]
    if "FCL simplified" in timing.index:
        s, hs = _single(timing.loc["FCL simplified"])
        low, high = (1 - (s + hs) / (f - hf)) * 100, (1 - (s - hs) / (f + hf)) * 100
        acc = float(timing.at["FCL simplified", "test accuracy (one model)"])
        fp = float(timing.at["FCL simplified", "FP rate"])
        word = _ratio_word(1 + low / 100, 1 + high / 100, 1 + paper.TIMING["simplified_faster_pct"] / 100)
        out.append(
            (
                "FCL on the simplified model is faster, at the cost of false positives",
                f"{paper.TIMING['simplified_faster_pct']} % faster, accuracy {paper.SIMPLIFIED_FCL_ACCURACY}",
                f"{(1 - s / f) * 100:.0f} % [{low:.0f}, {high:.0f}] faster, accuracy {acc:.4f} (FP rate {fp:.3f})",
                word if fp > 0 else NOT_FOUND,
            )
        )
    spread = float(timing.at["FCL precise", "std [µs]"]) / float(fast["std [µs]"])
    out.append(
        (
            "A learned checker's time does not depend on the configuration; FCL's does",
            "FCL's std high, the models' low (Fig. times)",
            f"std of one call: {fast['std [µs]']} µs ({fast.name}) against {timing.at['FCL precise', 'std [µs]']}"
            f" µs (FCL precise), {spread:.0f}x",
            HOLDS if spread > 1 else OPPOSITE,
        )
    )
    return out


def synthetic_claim(runs: pd.DataFrame) -> tuple[str, str, str]:
    """(paper, ours, verdict) of the 2D study from its runs: encoded minus raw test accuracy in points, with
    Welch's 95 % interval (statistics.contrast_interval, as the section's test)."""
    raw, enc = (runs[runs.input == k].test_accuracy.to_numpy() * 100 for k in ("raw", "encoded"))
    diff, low, high = statistics.contrast_interval([enc], [raw])
    theirs = (paper.SYNTHETIC_ACCURACY[1] - paper.SYNTHETIC_ACCURACY[0]) * 100
    if low > 0:
        word = SMALLER if high < theirs else HOLDS
    else:
        word = OPPOSITE if high < 0 else NOT_FOUND  # NaN bounds (no spread): nothing shown either way
    return f"{theirs:+.1f} points", f"{diff:+.1f} [{low:+.1f}, {high:+.1f}] points", word


def report_tables(folder: Path) -> dict[str, pd.DataFrame]:
    """Every table the report wrote into `folder`, by name, as compare reads them (an empty table's CSV,
    a bare '""' line, left out)."""
    return {p.stem: read_table(p) for p in folder.glob("*.csv") if p.stat().st_size > 3}


def claims(table: dict[str, pd.DataFrame], rows: int, synthetic: pd.DataFrame | None = None) -> list[Claim]:
    """Every claim's row from the report's tables (`report_tables`; `rows`: the training rows of the
    accuracy tables) and the 2D study's runs (`synthetic`)."""
    out = []
    at = f"{rows:,} rows"
    for name, words, models, where in (
        ("comparison-mlp", "Positional encoding raises the MLPs' accuracy (about 1 %)", None, "mlps"),
        (
            "comparison-nets",
            "It raises the NeRF-like networks' accuracy (NeRF_MLP+BN the most)",
            list(paper.COMPARISON_NETS),
            "nerf",
        ),
        (
            "comparison-other",
            "It raises the classical classifiers' accuracy, all but the random forest",
            None,
            "classical",
        ),
    ):
        theirs, ours, word = gain_claim(table.get(name, pd.DataFrame()), name, models)
        out.append(Claim(words, theirs, ours if ours == "-" else f"{ours} ({at})", word, where))
    if synthetic is not None and len(synthetic):
        theirs, ours, word = synthetic_claim(synthetic)
        out.append(Claim("It raises a small MLP's accuracy on the 2D circles task", theirs, ours, word, "2d"))
    if "timing" in table:
        out += [Claim(*c, "checker") for c in timing_claims(table["timing"])]
    return out


def section(study: Study) -> Render:
    """The findings table (findings.csv) and what the study adds, computed when the report is rendered:
    after every other section has written its tables."""
    rows = study.train_rows()

    @cache
    def lines() -> tuple[str, ...]:
        tables = report_tables(study.ctx.out)
        found = claims(tables, rows, pd.read_csv(study.ctx.input("synthetic", "runs")))
        df = pd.DataFrame([vars(c) for c in found]).set_index("claim")
        shown = df.assign(section=[link(a) for a in df.section])
        study.table(df, "findings", "The paper's claims and our answers")
        return tuple(
            prose("findings", table=shown.to_markdown(), rule=VERDICT_RULE, adds=adds(study, tables))
        )

    return lambda prefix: list(lines())


def adds(study: Study, table: dict[str, pd.DataFrame]) -> list[str]:
    """What this study measures that the paper does not, from the report's own tables: convergence, the
    cost of choosing L on the test split, the checker a planner should call."""
    out = []
    if "sensitivity" in table:
        s = table["sensitivity"]
        bad = [m for m in s.index if s.at[m, "converged"] != "converged"]
        out.append(
            f"**Convergence, measured.** {len(s) - len(bad)} of {len(s)} rows of the MLP and network tables "
            "keep their accuracy (mean change under the tolerance, 95 % interval holding 0) when trained with "
            "twice the patience and epoch cap" + (f"; not: {', '.join(bad)}." if bad else ".")
        )
    gains = [
        (c, float(t.at["gain [points]", c]), float(t.at["gain [points] (the paper's way)", c]))
        for name in ("comparison-mlp", "comparison-nets", "comparison-other")
        if name in table
        for t in [table[name]]
        for c in t.columns
    ]
    if gains:
        over = [(c, b - a) for c, a, b in gains if b > a]
        out.append(
            f"**Selection on validation.** Choosing each model's L on the test split, as the paper did, "
            f"would raise the gain of {len(over)} of {len(gains)} models"
            + (
                f", by up to {max(d for _, d in over):.2f} points ({max(over, key=lambda x: x[1])[0]})."
                if over
                else "."
            )
        )
    timed = pd.read_csv(study.ctx.input("timing", "timing"))
    chosen, coal = decision.candidates(timed), decision.exact(timed, "coal", "precise")
    if len(chosen) and coal is not None:
        best = chosen.iloc[0]
        out.append(
            f"**For planners.** The fastest checker with FN rate at most {decision.FN_TARGET:g} and FP rate at "
            f"most {decision.FP_TARGET:g} is {decision.label(best)}: {best.single_us_mean:.1f} µs a call, "
            f"{coal.single_us_mean / best.single_us_mean:.1f}x faster than coal on the precise model "
            f"({link('checker')})."
        )
    return out


# The section each claim links to: its label in the table and its heading (an anchor by navigation.anchor).
HEADINGS = {
    "mlps": ("Table 2", "MLPs with and without positional encoding (paper Table 2)"),
    "nerf": ("Table 3", "NeRF-like networks with and without positional encoding (paper Table 3)"),
    "classical": ("Table 4", "Classical classifiers with and without positional encoding (paper Table 4)"),
    "2d": ("2D study", "2D synthetic study (paper: Preliminary experiments in 2D space, Fig. circles)"),
    "checker": ("Which checker", "Which checker: time and errors against FCL (paper Fig. times)"),
}


def link(key: str) -> str:
    """A Markdown link to the section of HEADINGS' `key`."""
    text, heading = HEADINGS[key]
    return f"[{text}](#{anchor(heading)})"
