"""Guards of the repository itself: what a fresh clone holds must work on any machine.

A tracked symbolic link must point at a file or folder inside the checkout (a committed `.venv` link
to this machine's /tmp dangled in every clone and broke both README commands), and no virtual
environment, cache or generated artefact may be tracked, except the committed default report. The
README and docs/ are checked against the code: the stage tables against the stages' declarations, the
module map of docs/architecture.md against the modules under pipeline/ and stages/, every relative link
against the files (and headings) it points at, and the README against its size budget.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
from pathlib import Path, PurePosixPath

import pytest

from pipeline.engine import code_keys, declarations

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
# the default profile's report; the study across robots' report, tables and figure
COMMITTED_RESULTS = (
    "results/README.md",  # python -m pipeline summary: the reports joined
    "results/report.md",
    "results/report/",
    "results/scale/report.md",  # `make scale`: the paper's rows at its scale
    "results/scale/report/",
    "results/robots/report.md",
    "results/robots/gains.csv",
    "results/robots/gains.png",
    "results/robots/planning.csv",
)
IGNORED_IN_REPORT = tuple(  # machine-specific
    f"results/{folder}report/{name}"
    for folder in ("", "scale/")
    for name in ("stage.json", "params.resolved.yaml")
)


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


def test_the_stage_table_lists_what_each_stage_declares():
    """The README's stage table: one row per stage, in
    declarations.STAGE_ORDER, whose 'reads' column is the stage's PARAMS (in backticks) and then its DEPS (the
    report: 'all above'), and whose 'writes' column names every output its OUTPUTS declare."""

    lines = (ROOT / "README.md").read_text().splitlines()
    start = lines.index("| stage | reads | writes |") + 2
    rows, writes = {}, {}
    for line in lines[start:]:
        if not line.startswith("| `"):
            break
        stage, reads = (c.strip() for c in line.strip("|").split(" | ")[:2])
        rows[stage.strip("`")] = reads
        writes[stage.strip("`")] = line.strip("|").split(" | ")[2]
    assert list(rows) == list(declarations.STAGE_ORDER)
    for stage, reads in rows.items():
        dec = declarations.declaration(stage)
        deps = ["all above"] if stage == "report" else list(dec.deps)
        assert reads == ", ".join([f"`{k}`" for k in dec.params] + deps), stage
        for name, pattern in declarations.stage_module(
            stage
        ).OUTPUTS.items():  # every declared output, its fixed parts at least
            assert all(piece in writes[stage] for piece in pattern.split("{}")), (stage, name, pattern)


def test_the_params_table_names_the_stages_keyed_on_each_section():
    """docs/stages.md's params table: its 'stages keyed on it' column is what the stages' PARAMS declare,
    in declarations.STAGE_ORDER: a stage that reads the whole section by name, one that reads a key of it with
    the key in backticks; 'none' where no stage reads it."""
    from pipeline.engine.config import Params

    def keyed_on(section: str) -> str:
        out = []
        for stage in declarations.STAGE_ORDER:
            for p in declarations.declaration(stage).params:
                out += (
                    [stage] if p == section else [f"{stage} (`{p}`)"] if p.startswith(section + ".") else []
                )
        return ", ".join(out) or "none"

    rows = {}
    for line in (ROOT / "docs" / "stages.md").read_text().splitlines():
        m = re.match(r"\| `(\w+)` \| .* \| (.*) \|$", line)
        if m and m.group(1) in Params.model_fields:
            rows[m.group(1)] = m.group(2)
    assert set(rows) == set(Params.model_fields)
    for section, column in rows.items():
        assert column.split(" (changes")[0] == keyed_on(section), section


def test_every_artefact_file_name_is_spelt_once():
    """A file name a stage declares in OUTPUTS appears as a string nowhere else in the stages' code (every
    module a stage imports): consumers reach it through ctx.input(stage, name) (or a library reader given
    the path). Drivers outside the stages (the robots study) name their own files."""
    import ast

    declared = {
        pattern: stage
        for stage in declarations.STAGE_ORDER
        for pattern in declarations.stage_module(stage).OUTPUTS.values()
        if "{}" not in pattern
    }
    spelt = []
    closure = sorted(
        {f for stage in declarations.STAGE_ORDER for f in code_keys.code_closure(f"stages.{stage}")}
    )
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


README_BUDGET = 15 * 1024  # bytes: a README a newcomer reads in five minutes; the details live in docs/
MODULE_MAP = ROOT / "docs" / "architecture.md"
MODULE_PACKAGES = ("pipeline", "stages")  # the folders whose every module the map must list


def test_the_readme_stays_within_its_budget():
    size = len((ROOT / "README.md").read_bytes())
    assert size <= README_BUDGET, f"README.md is {size} bytes, over {README_BUDGET}: move details to docs/"


def _without_code_blocks(text: str) -> str:
    """Markdown text with its fenced code blocks blanked (a '#' comment there is no heading, and code
    such as `a[i](x)` is no link)."""
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


def _anchors(text: str) -> set[str]:
    """The anchors GitHub gives a Markdown file's headings: lower case, punctuation dropped, spaces to
    hyphens, a repeated heading suffixed -1, -2, ..."""
    seen: dict[str, int] = {}
    anchors = set()
    for heading in re.findall(r"^#{1,6}\s+(.+?)\s*#*$", _without_code_blocks(text), flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchors.add(slug if n == 0 else f"{slug}-{n}")
    return anchors


def link_problems(document: Path, root: Path = ROOT) -> list[str]:
    """Every relative link of a Markdown file whose target file does not exist, or whose #anchor names
    no heading of that file (absolute URLs and mail links aside)."""
    text = document.read_text()
    problems = []
    for target in re.findall(r"\]\(([^)\s]+)\)", _without_code_blocks(text)):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        file = (document.parent / path).resolve() if path else document
        where = f"{document.relative_to(root).as_posix()}: {target}"
        if not file.exists():
            problems.append(f"{where}: no such file")
        elif anchor and file.suffix == ".md" and anchor not in _anchors(file.read_text()):
            problems.append(f"{where}: no heading #{anchor} in {file.name}")
    return problems


def _documents() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_every_relative_link_in_the_readme_and_docs_resolves():
    assert (ROOT / "docs").is_dir(), "docs/ is missing"
    problems = [p for document in _documents() for p in link_problems(document)]
    assert problems == [], problems


def test_the_link_check_catches_a_missing_file_and_a_missing_heading(tmp_path: Path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "a.md").write_text("# A\n\n## The engine: keys\n\n```\n# not a heading\n```\n")
    doc = tmp_path / "README.md"
    doc.write_text(
        "[ok](docs/a.md) [ok](docs/a.md#the-engine-keys) [web](https://example.org/x) [self](#top)\n"
        "# Top\n[gone](docs/b.md) [bad](docs/a.md#not-a-heading)\n```\n[code](nowhere.md)\n```\n"
    )
    assert link_problems(doc, tmp_path) == [
        "README.md: docs/b.md: no such file",
        "README.md: docs/a.md#not-a-heading: no heading #not-a-heading in a.md",
    ]


def documented_modules(text: str) -> list[str]:
    """The module paths of the module map: the first cell of each table row of its 'Module map' section,
    when it is a backticked .py path."""
    section = text.split("\n## Module map", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^\| `([\w/]+\.py)` \|", section, flags=re.M)


def python_modules(root: Path) -> set[str]:
    """Every Python module under the packages of MODULE_PACKAGES, by path relative to `root`, the
    packages' __init__.py files and caches aside."""
    return {
        f.relative_to(root).as_posix()
        for package in MODULE_PACKAGES
        for f in (root / package).rglob("*.py")
        if f.name != "__init__.py" and "__pycache__" not in f.parts
    }


def test_the_module_map_lists_exactly_the_modules_under_pipeline_and_stages():
    listed = documented_modules(MODULE_MAP.read_text())
    duplicated = sorted({m for m in listed if listed.count(m) > 1})
    assert not duplicated, f"listed more than once in docs/architecture.md: {duplicated}"
    inits = {m for m in listed if m.endswith("/__init__.py")}  # optional, but only where they exist
    missing_inits = sorted(m for m in inits if not (ROOT / m).is_file())
    actual = python_modules(ROOT)
    assert {
        "missing from the map": sorted(actual - set(listed)),
        "in the map but not in the tree": sorted(set(listed) - inits - actual) + missing_inits,
    } == {"missing from the map": [], "in the map but not in the tree": []}
    assert "pipeline/engine/runner.py" in listed  # the parser found the map at all


def test_the_module_map_check_sees_a_missing_and_an_extra_module(tmp_path: Path):
    for f in ("pipeline/__init__.py", "pipeline/a.py", "pipeline/sub/b.py", "stages/s.py"):
        (tmp_path / f).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f).write_text("")
    text = "# X\n\n## Module map\n\n| module | what |\n|---|---|\n| `pipeline/a.py` | a |\n| `pipeline/gone.py` | g |\n\n## Next\n| `stages/s.py` | s |\n"  # noqa: E501
    listed = set(documented_modules(text))
    actual = python_modules(tmp_path)
    assert actual == {"pipeline/a.py", "pipeline/sub/b.py", "stages/s.py"}
    assert (actual - listed, listed - actual) == ({"pipeline/sub/b.py", "stages/s.py"}, {"pipeline/gone.py"})


# The layers of pipeline/, lowest first: a module imports only its own layer and those below.
LAYERS = ("engine", "labelling", "learning", "deployment", "studies", "report")
# The one exception: the params' validation reads the family and architecture names from the registry,
# whose modules import no model code at their top level (checked below), so `status` stays fast.
REGISTRY = {"pipeline.learning.families", "pipeline.learning.paper_results"}
MODEL_CODE = ("sklearn", "torch", "xgboost", "ConfigSpace", "smac", "onnx", "skl2onnx")


def upward_imports(root: Path) -> list[str]:
    """'module -> imported' for every import of a higher layer (the registry's exception aside)."""
    rank = {layer: i for i, layer in enumerate(LAYERS)}
    found = []
    for f in sorted((root / "pipeline").rglob("*.py")):
        layer = f.relative_to(root / "pipeline").parts[0]
        if layer not in rank:
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                parts = name.split(".")
                if parts[0] == "pipeline" and len(parts) > 1 and rank.get(parts[1], -1) > rank[layer]:
                    if not (layer == "engine" and name in REGISTRY):
                        found.append(f"{f.relative_to(root).as_posix()} -> {name}")
    return found


def top_level_imports(path: Path) -> set[str]:
    """The top-level packages a module imports at its top level (not inside a function)."""
    found = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module.split(".")[0])
    return found


def test_no_layer_imports_one_above_it():
    assert upward_imports(ROOT) == []
    for module in REGISTRY:
        heavy = top_level_imports(ROOT / (module.replace(".", "/") + ".py")) & set(MODEL_CODE)
        assert not heavy, f"{module} imports model code at its top level: {sorted(heavy)}"


def test_the_layer_check_sees_an_upward_import(tmp_path: Path):
    for f, text in {
        "pipeline/labelling/a.py": "from pipeline.learning import b\n",
        "pipeline/learning/b.py": "from pipeline.labelling import a\n",
        "pipeline/engine/config.py": "from pipeline.learning.families import X\nimport pipeline.report.c\n",
    }.items():
        (tmp_path / f).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f).write_text(text)
    assert upward_imports(tmp_path) == [
        "pipeline/engine/config.py -> pipeline.report.c",
        "pipeline/labelling/a.py -> pipeline.learning",
    ]
