"""A finished stage's record (stage.json) and what guards it: the hash of every output and unit file, so
an artefact edited or deleted since, or a damaged unit, is named and rebuilt."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

STAGE_FILE = "stage.json"
RESOLVED_PARAMS = "params.resolved.yaml"


def read_stage(root: Path, name: str) -> dict | None:
    """The stage.json of stage `name` under `root` as a dict, or None where it is missing or unreadable."""
    f = root / name / STAGE_FILE
    try:
        return json.loads(f.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def output_files(folder: Path) -> dict[str, list]:
    """[size, mtime_ns, sha256] of every file a stage wrote, by path relative to its folder (its record
    and resolved params aside): what `status` checks an artefact (or a unit) against."""
    out = {}
    if not folder.is_dir():
        return out
    for f in sorted(folder.rglob("*")):
        if f.is_file() and f.name not in (STAGE_FILE, RESOLVED_PARAMS):
            st = f.stat()
            out[str(f.relative_to(folder))] = [st.st_size, st.st_mtime_ns, _sha256(f)]
    return out


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _changed(folder: Path, recorded: dict[str, list]) -> dict[str, str]:
    """Recorded file -> 'deleted' or 'edited' where it is now missing or its content changed (size and mtime
    unchanged is trusted; otherwise the file is hashed, so a touch alone changes nothing)."""
    bad = {}
    for rel, (size, mtime_ns, sha) in recorded.items():
        f = folder / rel
        if not f.is_file():
            bad[rel] = "deleted"
            continue
        st = f.stat()
        if (st.st_size, st.st_mtime_ns) != (size, mtime_ns) and _sha256(f) != sha:
            bad[rel] = "edited"
    return bad


def tampered(folder: Path, recorded: dict[str, list]) -> list[str]:
    """The recorded outputs of a stage that are now missing or whose content changed."""
    return [f"{rel} {what}" for rel, what in _changed(folder, recorded).items()]


def _parses(path: Path) -> bool:
    try:
        json.loads(path.read_text())
        return True
    except (json.JSONDecodeError, UnicodeDecodeError):
        return False


def damaged_units(units: Path, recorded: dict[str, list]) -> list[str]:
    """The unit files of a stage's <root>/.units/<stage>/ that would feed it bad data: a file whose content
    differs from what the stage's last finished run recorded, or a JSON file that does not parse (a unit
    written since, by a run that was killed, has no record). A deleted unit is not damaged: it is refit."""
    if not units.is_dir():
        return []
    edited = {rel for rel, what in _changed(units, recorded).items() if what == "edited"}
    fresh = {rel for rel in recorded if rel not in edited}
    unparsed = {
        str(f.relative_to(units))
        for f in units.glob("[!.]*.json")  # a dot-file is an atomic write in flight, not a unit
        if str(f.relative_to(units)) not in fresh and not _parses(f)
    }
    return sorted(edited | unparsed)


def heal(units: Path, damaged: list[str], log) -> None:
    """Remove every file of each damaged unit (a unit is the files of one stem, as key.json and key.joblib),
    so that the stage fits that unit again and reuses the rest."""
    stems = {Path(rel).stem for rel in damaged}
    for f in units.iterdir():
        if f.stem in stems:
            f.unlink()
    log(f"rebuilding {len(stems)} damaged unit(s): {', '.join(sorted(stems))}")
