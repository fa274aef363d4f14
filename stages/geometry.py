"""geometry: the robot's two collision models (the paper's Fig. "fcl_models"), drawn from the meshes the
checker loads: the precise model (visual geometry, the labels' ground truth) and the simplified one
(collision elements, or convex hulls of the visual geometry), posed at the default configuration.

Writes models.png (each model shaded and as a wireframe) and geometry.csv (geometry, link, triangles drawn;
primitives such as boxes and cylinders are drawn tessellated, FCL checks them as primitives).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from pipeline.labelling import dataset, robot
from pipeline.report import mesh_figure

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "geometry"
PARAMS = ("robot",)
DEPS = ("generate",)  # its key covers the URDF's and the meshes' bytes
PACKAGES = ("numpy", "trimesh", "yourdfpy", "matplotlib")
OUTPUTS = {"geometry": "geometry.csv", "models": "models.png"}


def run(ctx: Context) -> dict:
    """Draw the robot's precise and simplified models into models.png and count their triangles per
    link into geometry.csv; returns the triangle totals for stage.json."""
    p = ctx.params.robot
    bot = dataset.labelled_robot(ctx.input("generate", "manifest"), p.urdf, p.packages)
    q = bot.default_configuration()[None]
    models, rows = {}, []
    for geometry in robot.GEOMETRIES:
        meshes = bot.link_meshes(geometry)
        world = bot.fk(q, list(meshes))[0]  # (links, 4, 4)
        models[geometry] = [
            (m.vertices @ T[:3, :3].T + T[:3, 3], np.asarray(m.faces)) for m, T in zip(meshes.values(), world)
        ]
        rows += [
            {"geometry": geometry, "link": link, "triangles": len(m.faces)} for link, m in meshes.items()
        ]
    table = pd.DataFrame(rows)
    table.to_csv(ctx.output("geometry"), index=False)
    total = table.groupby("geometry").triangles.sum()
    titles = {
        "precise": f"precise (visual meshes): {total['precise']:,} triangles",
        "simplified": f"simplified ({bot.simplified_source}): {total['simplified']:,} triangles",
    }
    mesh_figure.plot_models(models, titles, ctx.output("models"))
    return {"triangles": {g: int(n) for g, n in total.items()}}
