"""Guards of the repository itself: what a fresh clone holds must work on any machine.

A tracked symbolic link must point at a file or folder inside the checkout (a committed `.venv` link
to this machine's /tmp dangled in every clone and broke both README commands), and no virtual
environment, cache or generated artefact may be tracked, except the committed default report.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parents[1]
# path components that mark an environment, a cache or a build folder
FORBIDDEN_PARTS = (
    "__pycache__",
    ".pytest_cache",
    ".mypy_cache",
    ".ruff_cache",
    "smac3_output",
    "node_modules",
    "build",
)
COMMITTED_RESULTS = (
    "results/report.md",
    "results/report/",
    "results/robots/report.md",
    "results/robots/gains.csv",
    "results/robots/gains.png",
)  # the default profile's report; the study across robots' report, table and figure
IGNORED_IN_REPORT = ("results/report/stage.json", "results/report/params.resolved.yaml")  # machine-specific


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True, text=True).stdout


def _forbidden(path: str) -> str | None:
    """Why a tracked path should not be in the repository, or None."""
    parts = PurePosixPath(path).parts
    for part in parts[:-1] if len(parts) > 1 else ():
        if (
            part.startswith(".venv")
            or part == "venv"
            or part.endswith(".egg-info")
            or part in FORBIDDEN_PARTS
        ):
            return f"{path}: inside an environment, cache or build folder ({part}/)"
    if parts[0].startswith(".venv") or parts[-1] == "pyvenv.cfg":
        return f"{path}: a virtual environment"
    if parts[0] == "results" and (not path.startswith(COMMITTED_RESULTS) or path in IGNORED_IN_REPORT):
        return f"{path}: a generated artefact (only {', '.join(COMMITTED_RESULTS)} are committed)"
    return None


def repository_problems(repo: Path) -> list[str]:
    """Every tracked symbolic link that dangles or points outside `repo`, and every tracked file that
    belongs to an environment, a cache or the results folder (the committed report aside)."""
    repo = repo.resolve()
    problems = []
    for line in _git(repo, "ls-files", "-s", "-z").split("\0"):
        if not line:
            continue
        meta, path = line.split("\t", 1)
        if meta.startswith("120000"):  # git's mode of a symbolic link
            link = repo / path
            target = os.readlink(link)
            resolved = (link.parent / target).resolve()
            if not resolved.is_relative_to(repo):
                problems.append(f"{path}: symbolic link to {target}, outside the repository")
            elif not resolved.exists():
                problems.append(f"{path}: symbolic link to {target}, which does not exist")
        why = _forbidden(path)
        if why:
            problems.append(why)
    return problems


def test_the_repository_holds_no_dangling_or_outside_link_and_no_environment():
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout (an installed copy has no repository to guard)")
    assert repository_problems(ROOT) == []


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_the_guard_fails_on_each_kind_of_problem(tmp_path: Path):
    repo = tmp_path / "repo"
    (repo / "pipeline").mkdir(parents=True)
    _git(repo, "init", "-q")
    (repo / "pipeline" / "a.py").write_text("x = 1\n")
    (repo / "pipeline" / "inside").symlink_to("a.py")  # fine: inside and existing
    _git(repo, "add", "-A")
    assert repository_problems(repo) == []

    (repo / ".venv").symlink_to(tmp_path / "gone")  # the committed .venv of commit 3232c2d
    (repo / "outside").symlink_to(tmp_path)
    (repo / "broken").symlink_to("pipeline/missing.py")
    for path in (
        "env2/.venv-x/bin/python",
        "pipeline/__pycache__/a.pyc",
        "results/train/runs.csv",
        "results/report/stage.json",
        "results/report/table.csv",
        "results/report.md",
    ):
        (repo / path).parent.mkdir(parents=True, exist_ok=True)
        (repo / path).write_text("")
    _git(repo, "add", "-f", "-A")
    problems = repository_problems(repo)
    flagged = {line.split(":", 1)[0] for line in problems}
    assert flagged == {
        ".venv",
        "outside",
        "broken",
        "env2/.venv-x/bin/python",
        "pipeline/__pycache__/a.pyc",
        "results/train/runs.csv",
        "results/report/stage.json",
    }, problems
    assert "broken: symbolic link to pipeline/missing.py, which does not exist" in problems
    assert f".venv: symbolic link to {tmp_path / 'gone'}, outside the repository" in problems


def test_the_readme_stage_table_lists_what_each_stage_declares():
    """The README's 'Stages and artefacts' table: one row per stage, in order, whose 'reads' column is
    the stage's PARAMS (in backticks) and then its DEPS (the report: 'all above'), and whose 'writes'
    column names every output its OUTPUTS declare."""
    from pipeline.engine import runner

    lines = (ROOT / "README.md").read_text().splitlines()
    start = lines.index("| stage | reads | writes |") + 2
    rows, writes = {}, {}
    for line in lines[start:]:
        if not line.startswith("| `"):
            break
        stage, reads = (c.strip() for c in line.strip("|").split(" | ")[:2])
        rows[stage.strip("`")] = reads
        writes[stage.strip("`")] = line.strip("|").split(" | ")[2]
    assert list(rows) == list(runner.STAGE_ORDER)
    for stage, reads in rows.items():
        dec = runner.declaration(stage)
        deps = ["all above"] if stage == "report" else list(dec.deps)
        assert reads == ", ".join([f"`{k}`" for k in dec.params] + deps), stage
        for name, pattern in runner.stage_module(
            stage
        ).OUTPUTS.items():  # every declared output, its fixed parts at least
            assert all(piece in writes[stage] for piece in pattern.split("{}")), (stage, name, pattern)


def test_every_artefact_file_name_is_spelt_once():
    """A file name a stage declares in OUTPUTS appears as a string nowhere else in the stages' code (every
    module a stage imports): consumers reach it through ctx.input(stage, name) (or a library reader given
    the path). Drivers outside the stages (the robots study) name their own files."""
    import ast

    from pipeline.engine import runner

    declared = {
        pattern: stage
        for stage in runner.STAGE_ORDER
        for pattern in runner.stage_module(stage).OUTPUTS.values()
        if "{}" not in pattern
    }
    spelt = []
    closure = sorted({f for stage in runner.STAGE_ORDER for f in runner.code_closure(f"stages.{stage}")})
    for path in (ROOT / f for f in closure):
        tree = ast.parse(path.read_text())
        outputs = [
            n.value
            for n in tree.body
            if isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "OUTPUTS" for t in n.targets)
        ]
        inside = {id(c) for o in outputs for c in ast.walk(o)}
        spelt += [
            (path.relative_to(ROOT).as_posix(), node.lineno, node.value)
            for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and node.value in declared and id(node) not in inside
        ]
    assert not spelt, spelt
