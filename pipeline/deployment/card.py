"""An exported model's card on disk: its file names and how it is read (the export stage writes it,
pipeline.deployment.packaging builds it; fields in pipeline.deployment.checker's docstring)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pipeline.engine.errors import PipelineError

CARD_SUFFIX = ".card.json"
POOL_SUFFIX = "-pool"  # file stem suffix of a checker retrained at the paper's scale (export.pool)


def read_card(path: str | Path) -> dict[str, Any]:
    """The model card of an exported model: `<name>.card.json`, given it or `<name>.onnx` beside it."""
    path = Path(path)
    card_path = path.with_suffix("").with_suffix(CARD_SUFFIX) if path.suffix == ".onnx" else path
    if not card_path.is_file():
        raise PipelineError(f"model file not found: {card_path}")
    try:
        return json.loads(card_path.read_text())
    except json.JSONDecodeError as exc:
        raise PipelineError(f"{card_path}: not a valid model card ({exc})") from None
