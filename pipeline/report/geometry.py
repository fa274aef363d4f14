"""The robot's two collision models (paper Fig. fcl_models): triangles per geometry beside the paper's,
and the geometry stage's drawing of both."""

from __future__ import annotations

import shutil

import pandas as pd

from pipeline.learning import paper_results
from pipeline.report.common import Render, Study
from pipeline.report.prose import prose


def section(study: Study) -> Render:
    """From the geometry stage's geometry.csv and the manifest: table geometry (triangles per model beside
    the paper's robot), the geometry stage's drawing copied as figure models, and their section."""
    ctx, manifest = study.ctx, study.manifest
    geo = pd.read_csv(ctx.input("geometry", "geometry"))
    shutil.copy(ctx.input("geometry", "models"), study.figure("models"))
    totals = geo.groupby("geometry").agg(links=("link", "count"), **{"triangles drawn": ("triangles", "sum")})
    totals["FCL mesh triangles"] = [manifest["triangles"][g] for g in totals.index]
    totals["FCL primitives"] = [manifest["primitives"][g] for g in totals.index]
    totals["paper's robot: triangles"] = [
        paper_results.PRECISE_TRIANGLES if g == "precise" else paper_results.SIMPLIFIED_TRIANGLES
        for g in totals.index
    ]
    md = study.table(totals, "geometry", "Triangles of the robot's two collision models")
    return lambda prefix: prose("geometry", table=md, prefix=prefix)
