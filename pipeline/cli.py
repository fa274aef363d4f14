"""Command line: `python -m pipeline run [STAGE...]`, `python -m pipeline status`,
`python -m pipeline check --model PATH q1 ... qn` (an exported learned checker) and
`python -m pipeline robots` (the study across robots of robots.yaml) and `python -m pipeline compare A B`
(two runs' report tables, cell by cell and verdict by verdict) and `python -m pipeline summary` (the
committed reports' answers to the paper's claims, side by side, in results/README.md)."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

from pipeline.engine import declarations, runner, signals
from pipeline.engine.config import DEFAULT_PROFILE, load_params
from pipeline.engine.errors import PipelineError


def results_root(params_file: Path, profile: str) -> Path:
    """results/ for the default profile, results/<profile>/ for the others (beside params.yaml)."""
    base = params_file.resolve().parent / "results"
    return base if profile == DEFAULT_PROFILE else base / profile


def parser() -> argparse.ArgumentParser:
    """The command line's parser: run and status, check, robots."""
    ap = argparse.ArgumentParser(prog="python -m pipeline", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    _add_stage_commands(sub)
    _add_check(sub)
    _add_robots(sub)
    _add_compare(sub)
    s = sub.add_parser(
        "summary",
        help="results/README.md: the paper's claims with every committed report's answer beside them",
    )
    s.add_argument("--root", type=Path, default=Path("results"), help="results folder (default: %(default)s)")
    s.add_argument(
        "--params", type=Path, default=Path("params.yaml"), help="params file (default: %(default)s)"
    )
    return ap


def _add_stage_commands(sub) -> None:
    for name, help_ in (
        ("run", "run stages (default: all) and the stale stages they need"),
        ("status", "show each stage as fresh, stale or missing"),
    ):
        p = sub.add_parser(name, help=help_)
        p.add_argument(
            "--profile", default=DEFAULT_PROFILE, help="profile in params.yaml (default: %(default)s)"
        )
        p.add_argument(
            "--params",
            type=Path,
            help="params file (default: params.yaml; for status --root R: the params R was built with)",
        )
        p.add_argument("--root", type=Path, help="results folder (default: results/ or results/<profile>/)")
        if name == "run":
            p.add_argument(
                "stages", nargs="*", metavar="STAGE", help=f"any of {', '.join(declarations.STAGE_ORDER)}"
            )
            p.add_argument("--jobs", type=int, help="worker processes (overrides execution.n_jobs)")


def _add_check(sub) -> None:
    c = sub.add_parser("check", help="answer free/collision for configurations with an exported model")
    c.add_argument(
        "--model", required=True, type=Path, help="an exported <model>.onnx (its .card.json beside it)"
    )
    c.add_argument(
        "q",
        nargs="*",
        type=float,
        help="one configuration: dof joint angles in radians, in the card's joint order",
    )
    c.add_argument("--input", type=Path, help="CSV file, one configuration per line (instead of q)")
    c.add_argument(
        "--threshold",
        type=float,
        help="decision threshold on the collision probability (default: the card's safe one)",
    )
    c.add_argument(
        "--mode",
        choices=("model", "cascade", "verified"),
        default="model",
        help="cascade: the model answers below its safe threshold (free) and above the card's cascade_high "
        "(collision), the compiled exact checker (coal) in between; verified: coal confirms every "
        "configuration the model does not call colliding (both need the robot)",
    )


def _add_robots(sub) -> None:
    r = sub.add_parser(
        "robots",
        help="the study across robots: each robot of robots.yaml through train, "
        "then gains.csv, gains.png and report.md",
    )
    r.add_argument(
        "--file",
        type=Path,
        default=Path("robots.yaml"),
        help="the study's robots, shared params and models (default: %(default)s)",
    )
    r.add_argument(
        "--params",
        type=Path,
        default=Path("params.yaml"),
        help="params file the overrides apply to (default: %(default)s)",
    )
    r.add_argument(
        "--root", type=Path, default=Path("results/robots"), help="results folder (default: %(default)s)"
    )
    r.add_argument("--jobs", type=int, help="worker processes (overrides execution.n_jobs)")


def _add_compare(sub) -> None:
    c = sub.add_parser(
        "compare",
        help="two report folders (two runs): equal cells per table and the corrected verdicts; "
        "exit 1 when a verdict differs",
    )
    c.add_argument("a", type=Path, help="a report folder (e.g. results/report)")
    c.add_argument("b", type=Path, help="the other")
    c.add_argument(
        "--show", type=int, default=5, help="differing cells listed per table (default: %(default)s)"
    )


def _compare(args) -> int:
    from pipeline.report import two_reports

    for folder in (args.a, args.b):
        if not any(folder.glob("*.csv")):
            raise PipelineError(f"{folder}: no report tables (*.csv) there")
    text, same = two_reports.render(args.a, args.b, args.show)
    print(text)
    return 0 if same else 1


# A loky worker whose memory grew 300 MB past its start (PyTorch's and numpy's allocators keep what a fit
# used) exits after its task and loky starts another: no task is lost, but the warning reads as a failure.
warnings.filterwarnings("ignore", "A worker stopped while some jobs were given to the executor", UserWarning)


def main(argv: list[str] | None = None) -> int:
    """Parse `argv` (None: sys.argv[1:]) and run its command; returns the exit status: 0, 2 after printing a
    PipelineError to stderr, or 128 + the signal's number after a stop signal (pipeline.engine.signals)."""
    args = parser().parse_args(argv)
    try:
        with signals.stop_on_signals():
            return _command(args)
    except PipelineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except signals.Stopped as stop:
        signals.end_children()
        print(f"stopped by {stop}: finished stages and units are kept; run again to resume", file=sys.stderr)
        return 128 + stop.signum
    except Exception as exc:
        distributed = sys.modules.get("distributed")  # loaded only where a stage ran on Dask
        if distributed is None or not isinstance(exc, distributed.KilledWorker):
            raise
        print(
            f"error: Dask lost every worker it gave one task to ({exc}); finished stages and units are kept: "
            "start workers and run again to resume",
            file=sys.stderr,
        )
        return 2


def _command(args) -> int:
    """The parsed command, run."""
    if args.command == "check":
        return _check(args)
    if args.command == "compare":
        return _compare(args)
    if args.command == "summary":
        from pipeline.report import summary

        print(summary.write(args.root, args.params))
        return 0
    if args.command == "robots":
        from pipeline.report import robots
        from pipeline.studies import robots_study

        study = robots_study.load_study(args.file)
        robots_study.run(study, args.params, args.root, args.jobs)
        robots.write(study, args.root)
        return 0
    return _stages(args)


def _stages(args) -> int:
    """`status` or `run` on the params and results folder the arguments name."""
    if args.command == "status" and args.root is not None and args.params is None:
        root = args.root
        params, resolved, source = runner.built_with(root)
        print(
            f"judged against the params {root} was built with ({source}, profile {resolved['profile']}); "
            f"--params FILE compares with a file"
        )
    else:
        args.params = args.params or Path("params.yaml")
        params, resolved = load_params(args.params, args.profile)
        root = args.root or results_root(args.params, args.profile)
    if args.command == "status":
        holder = runner.lock_holder(root)
        if holder:
            print(f"running now: pid {holder['pid']}, started {holder['started']} ({holder['command']})")
        for name, state, why in runner.status(root, resolved, params):
            print(f"{name:<9} {state:<8} {why}")
        return 0
    unknown = [s for s in args.stages if s not in declarations.STAGE_ORDER]
    if unknown:
        raise PipelineError(f"unknown stage {unknown}; stages are {list(declarations.STAGE_ORDER)}")
    did = runner.run(root, params, resolved, args.stages or None, args.jobs)
    if not any(did.values()):
        print("everything is fresh: no work done")
    return 0


def _check(args) -> int:
    from pipeline.deployment.checker import LearnedChecker

    if (args.input is None) == (not args.q):
        raise PipelineError("give either q1 ... qn or --input FILE.csv")
    if args.input is not None:
        if not args.input.is_file():
            raise PipelineError(f"input file not found: {args.input}")
        try:
            q = np.loadtxt(args.input, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise PipelineError(f"{args.input}: not a CSV of numbers ({exc})") from None
    else:
        q = np.array([args.q])
    lc = LearnedChecker.load(args.model, threshold=args.threshold, mode=args.mode)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        p, hit = lc.predict_proba(q), lc.check(q)
    for w in caught[:1]:
        print(f"warning: {w.message}", file=sys.stderr)
    print(
        f"# {lc.card['model']} at L = {lc.card['L']}, threshold {lc.threshold:.4g}, mode "
        f"{lc.mode}, engine {lc.engine}; joints {', '.join(lc.joints)}"
    )
    for pi, h in zip(p, hit):
        print(f"{'collision' if h else 'free':<9} p={pi:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
