"""The report's sections in the order report.md shows them."""

from pipeline.report import (
    architectures,
    beside_paper,
    comparison,
    convergence,
    cspace,
    export,
    frequencies,
    geometry,
    header,
    loss,
    planning,
    safety,
    samplesize,
    searches,
    synthetic,
    timing,
)

# The report, in order: each entry writes its tables and figures and returns its renderer.
SECTIONS = (
    header.section,
    architectures.section,
    convergence.section,
    comparison.mlp,
    comparison.nets,
    frequencies.section,
    comparison.other,
    beside_paper.section,
    safety.section,
    timing.section,
    export.section,
    planning.section,
    synthetic.section,
    samplesize.section,
    loss.section,
    cspace.section,
    geometry.section,
    searches.section,
)
