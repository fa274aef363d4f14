"""Two report folders (two runs of the pipeline: other machines, other loads, other thread settings)
compared table by table: how many cells are equal, the largest numeric difference, and whether any
corrected verdict (a row "p (Holm ...)", its "*" and the sign of the gain above it) changed.

Used by `python -m pipeline compare A B`. Not part of any stage: it reads only the CSV tables the report
stage writes."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from pipeline.engine.declarations import artefact_name

NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


@dataclass(frozen=True)
class TableDiff:
    """One table in both folders: its cell count, the equal cells, the largest |a - b| over the numbers
    of cells that hold as many numbers in both, and the cells that differ (row, column, a, b)."""

    name: str
    cells: int
    equal: int
    largest: float
    differing: tuple[tuple[str, str, str, str], ...]


@dataclass(frozen=True)
class Verdict:
    """A corrected test of one table's column: 'up', 'down' (significant after Holm, by the gain's sign)
    or 'n.s.', in each folder."""

    table: str
    column: str
    row: str
    a: str
    b: str


def read_table(path: Path) -> pd.DataFrame:
    """A report CSV as strings, its first column as the row labels (a label's later occurrences as
    'label #2', ...; pandas already renames repeated columns), so that every cell has one address."""
    table = pd.read_csv(path, dtype=str, keep_default_na=False)
    labels = table.iloc[:, 0]
    count = labels.groupby(labels).cumcount()
    table.index = [lab if k == 0 else f"{lab} #{k + 1}" for lab, k in zip(labels, count)]
    return table.iloc[:, 1:]


def _numbers(cell: str) -> list[float]:
    return [float(x) for x in NUMBER.findall(cell)]


def diff_table(name: str, a: pd.DataFrame, b: pd.DataFrame) -> TableDiff:
    """Cell by cell over the rows and columns of either table (a cell that one table lacks reads
    '(absent)' and differs)."""
    rows = list(dict.fromkeys([*a.index, *b.index]))
    cols = list(dict.fromkeys([*a.columns, *b.columns]))
    equal, largest, differing = 0, 0.0, []
    for r in rows:
        for c in cols:
            x = a.at[r, c] if r in a.index and c in a.columns else "(absent)"
            y = b.at[r, c] if r in b.index and c in b.columns else "(absent)"
            if x == y:
                equal += 1
                continue
            differing.append((str(r), str(c), x, y))
            nx, ny = _numbers(x), _numbers(y)
            if nx and len(nx) == len(ny):
                largest = max(largest, *(abs(p - q) for p, q in zip(nx, ny)))
    return TableDiff(name, len(rows) * len(cols), equal, largest, tuple(differing))


def verdicts(name: str, table: pd.DataFrame) -> dict[tuple[str, str], str]:
    """(column, Holm row) -> 'up' / 'down' / 'n.s.': significant where the Holm cell carries '*', its
    direction the sign of the nearest '[points]' row above it that is not an interval."""
    out, gain_row = {}, None
    for label in table.index:
        if "[points]" in label and "CI" not in label:
            gain_row = label
        if label.startswith("p (Holm") or label.endswith("p (Holm)"):
            for col in table.columns:
                starred = "*" in table.at[label, col]
                gain = _numbers(table.at[gain_row, col]) if gain_row else []
                out[(col, label)] = ("up" if gain and gain[0] > 0 else "down") if starred else "n.s."
    return out


def compare(a_dir: Path, b_dir: Path) -> tuple[list[TableDiff], list[Verdict], list[str]]:
    """Every CSV table in both folders: their diffs, every corrected verdict of either (with both
    answers), and the tables found in one folder only."""
    a_names = {p.stem for p in a_dir.glob("*.csv")}
    b_names = {p.stem for p in b_dir.glob("*.csv")}
    diffs, found = [], []
    for name in sorted(a_names & b_names):
        a, b = read_table(a_dir / f"{name}.csv"), read_table(b_dir / f"{name}.csv")
        diffs.append(diff_table(name, a, b))
        va, vb = verdicts(name, a), verdicts(name, b)
        found += [
            Verdict(name, c, r, va.get((c, r), "(absent)"), vb.get((c, r), "(absent)"))
            for c, r in {**va, **vb}
        ]
    return diffs, found, sorted(a_names ^ b_names)


def host_line(folder: Path) -> str:
    """The folder's report header's "timed on" line: the CPU, its x86-64 level, the levels numpy's and
    PyTorch's loops ran at, and the versions."""
    report = folder / artefact_name("report", "report")
    lines = report.read_text().splitlines() if report.is_file() else []
    prefix = "- **timed on**: "
    return next((x.removeprefix(prefix) for x in lines if x.startswith(prefix)), f"not recorded ({report})")


def render(a_dir: Path, b_dir: Path, show: int = 5) -> tuple[str, bool]:
    """The comparison as text, and whether every corrected verdict is the same in both folders."""
    diffs, found, alone = compare(a_dir, b_dir)
    changed = [v for v in found if v.a != v.b]
    lines = [f"A: {a_dir}", f"B: {b_dir}", "", f"{'table':<16} {'cells':>6} {'equal':>6}  largest |A - B|"]
    for d in diffs:
        lines.append(f"{d.name:<16} {d.cells:>6} {d.equal:>6}  {d.largest:g}")
        lines += [f"    {r} | {c}: {x} -> {y}" for r, c, x, y in d.differing[:show]]
        if len(d.differing) > show:
            lines.append(f"    ... {len(d.differing) - show} more")
    if alone:
        lines.append(f"in one folder only: {', '.join(alone)}")
    if any(d.equal < d.cells for d in diffs):  # cells differ: on which hosts each side ran
        lines += ["", f"A timed on: {host_line(a_dir)}", f"B timed on: {host_line(b_dir)}"]
    lines += ["", f"corrected verdicts: {len(found) - len(changed)} of {len(found)} the same"]
    lines += [f"    {v.table} | {v.column} | {v.row}: {v.a} -> {v.b}" for v in changed]
    return "\n".join(lines), not changed
