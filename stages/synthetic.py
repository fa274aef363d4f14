"""synthetic: the paper's 2D study. A seeded field of circles labels uniform points of the unit square;
the paper's small MLP is trained `repeats` times on the raw point (2 inputs) and on the point encoded at L
(2 (1 + 2L) inputs), fixed epochs, and scored on the test split.

Writes field.json (circles, collision fraction, split sizes), runs.csv (input, L, repeat: train /
validation / test accuracy, fit seconds), curves.json (training loss per epoch per run) and maps.npz
(a grid over the square: the field's truth and repeat 0's predictions raw and encoded, for the figure).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from pipeline.engine import parallel
from pipeline.engine.atomic import write_json
from pipeline.learning.encoding import encoded_width
from pipeline.studies import synthetic_task

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "synthetic"
PARAMS = ("synthetic", "generate.split")
DEPS: tuple[str, ...] = ()
PACKAGES = ("numpy", "torch")
OUTPUTS = {"curves": "curves.json", "runs": "runs.csv", "maps": "maps.npz", "field": "field.json"}
MAP_RESOLUTION = 300  # grid cells per side of the figure's maps


def run(ctx: Context) -> dict:
    """Run the 2D circles study, raw against encoded, and write its runs and loss curves; returns the
    mean test accuracies for stage.json."""
    p, fr = ctx.params.synthetic, ctx.params.generate.split
    field = synthetic_task.circle_field(p.n_circles, p.radius, p.seed)
    xy, y = synthetic_task.sample(field, p.n_samples, p.seed)
    parts = synthetic_task.split(p.n_samples, (fr.train, fr.test, fr.validation))
    map_xy = synthetic_task.grid(MAP_RESOLUTION)
    net = synthetic_task.network(p.hidden, p.activation)
    tasks = [
        {
            "input": name,
            "L": L,
            "repeat": r,
            "net": net,
            "epochs": p.epochs,
            "batch_size": p.batch_size,
            "learning_rate": p.learning_rate,
        }
        for name, L in (("raw", 0), ("encoded", p.L))
        for r in range(p.repeats)
    ]
    rows, maps = [], {"truth": field.label(map_xy)}
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        for row in parallel.imap(synthetic_task.train_once, tasks, n_jobs, "synthetic", xy, y, parts, map_xy):
            m = row.pop("map")
            if m is not None:
                maps[row["input"]] = m
            rows.append(row)
    rows.sort(key=lambda r: (r["L"], r["repeat"]))
    write_json(ctx.output("curves"), {f"{r['input']}-r{r['repeat']}": r.pop("loss") for r in rows})
    runs = pd.DataFrame(rows)
    runs.to_csv(ctx.output("runs"), index=False)
    np.savez_compressed(
        ctx.output("maps"),
        resolution=MAP_RESOLUTION,
        **{k: v.reshape(MAP_RESOLUTION, MAP_RESOLUTION) for k, v in maps.items()},
    )
    write_json(
        ctx.output("field"),
        {
            **field.to_json(),
            "collision_fraction": float(y.mean()),
            "net": net,
            "inputs": {"raw": 2, "encoded": encoded_width(2, p.L)},
            "rows": {s: sl.stop - sl.start for s, sl in parts.items()},
        },
    )
    mean = runs.groupby("input").test_accuracy.mean()
    return {"raw": round(float(mean["raw"]), 4), "encoded": round(float(mean["encoded"]), 4)}
