"""report: report.md with the paper's tables beside ours, each table as CSV and LaTeX, figures as PNG.

Every choice (each model's L, the best models) is made on the validation split; accuracies are the test
split's. The report is the ordered list of its sections (`pipeline.report.sections`; one module each in
`pipeline.report`, holding its tables, figure and text). Writes into its folder: report.md, every
section's tables (.csv, .tex) and figures (.png), summary.csv (mean/std per model and L), and
report-linked.md, the same text with links into report/, which the runner publishes as <results>/report.md.
"""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "report"
PARAMS = (
    "report",
    "train",
    "sensitivity",
    "export",
    "timing.segment_step",
    "planning",
    "synthetic",
    "samplesize",
    "cspace.resolution",
)
DEPS = (
    "generate",
    "encode",
    "search",
    "train",
    "sensitivity",
    "export",
    "timing",
    "planning",
    "synthetic",
    "samplesize",
    "cspace",
    "geometry",
)
PACKAGES = ("numpy", "scipy", "pandas", "matplotlib")  # distributions whose versions its results depend on
OUTPUTS = {
    "report": "report.md",
    "linked": "report-linked.md",  # the same text with links into report/, for <results>/report.md
    "table_csv": "{}.csv",
    "table_tex": "{}.tex",
    "figure": "{}.png",
}
PUBLISH = {"linked": "report"}  # the runner copies it into <results>/ under report's name after the commit


def fingerprint(params) -> dict[str, str]:
    """The report's prose templates (pipeline/report/templates/), which are text, not code: their hashes
    key the report as its code does."""
    from pipeline.report.prose import TEMPLATES

    return {t.name: hashlib.sha256(t.read_bytes()).hexdigest() for t in sorted(TEMPLATES.glob("*.md"))}


def run(ctx: Context) -> dict:
    """Write report.md and every section's tables and figures from the upstream artefacts; returns the
    model count and the best model by validation for stage.json."""
    # here, not at the top: `status` imports this module for its fingerprint, and must not import plotting
    from pipeline.report.common import Study
    from pipeline.report.navigation import with_contents
    from pipeline.report.sections import SECTIONS

    study = Study.load(ctx, DEPS)
    study.summary.to_csv(ctx.output("table_csv", "summary"), index=False)
    renderers = [section(study) for section in SECTIONS]

    def render(prefix: str) -> str:
        return with_contents("\n".join(line for r in renderers for line in r(prefix)))

    ctx.output("report").write_text(render(""))
    ctx.output("linked").write_text(render("report/"))
    best = study.cmp.sort_values("val_operating").iloc[-1]
    return {"models": len(study.cmp), "best (validation)": best.model, "best L": int(best.operating_L)}
