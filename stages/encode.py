"""encode: the positional-encoding spec of every L in the grid, checked on the real data.

Encoded matrices are not stored: at the paper's size the grid L = 0..20 would be 15 GB of float32,
while encoding one split on load takes well under a second per L (measured here, written to
encoding.json), and a worker only ever holds the one L it trains on. Writes encoding.json.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from pipeline.engine.atomic import write_json
from pipeline.labelling import dataset
from pipeline.learning import encoding

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "encode"
PARAMS = ("encode",)
DEPS = ("generate",)
PACKAGES = ("numpy",)  # distributions whose versions its results depend on
OUTPUTS = {"encoding": "encoding.json"}  # the L grid and the encoding spec


def run(ctx: Context) -> dict:
    """Check every L's encoding spec on the real splits and write encoding.json; returns the grid and
    its widest input for stage.json."""
    df = pd.read_parquet(ctx.input("generate", "dataset"))
    joints = dataset.joint_columns(df)
    theta = df[joints].to_numpy()
    grid = {}
    for L in ctx.params.encode.L:
        t = time.perf_counter()
        X = encoding.positional_encoding(theta, L, dtype=np.float32)
        seconds = time.perf_counter() - t
        if X.shape != (len(df), encoding.encoded_width(len(joints), L)) or not np.isfinite(X).all():
            raise RuntimeError(f"encoding at L={L} produced shape {X.shape} or non-finite values")
        grid[str(L)] = {
            "L": L,
            "width": X.shape[1],
            "features": encoding.feature_names(joints, L),
            "bytes_float32_all_rows": int(X.nbytes),
            "encode_seconds_all_rows": round(seconds, 4),
        }
    spec = {"joints": joints, "rows": len(df), "dtype": "float32", "L": ctx.params.encode.L, "grid": grid}
    write_json(ctx.output("encoding"), spec)
    return {"L": ctx.params.encode.L, "max_width": max(v["width"] for v in grid.values())}
