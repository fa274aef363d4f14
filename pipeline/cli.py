"""Command line: `python -m pipeline run [STAGE...]` and `python -m pipeline status`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline import parallel, runner
from pipeline.config import DEFAULT_PROFILE, load_params
from pipeline.errors import PipelineError


def results_root(params_file: Path, profile: str) -> Path:
    """results/ for the default profile, results/<profile>/ for the others (beside params.yaml)."""
    base = params_file.resolve().parent / "results"
    return base if profile == DEFAULT_PROFILE else base / profile


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pipeline", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    for name, help_ in (("run", "run stages (default: all) and the stale stages they need"), ("status", "show each stage as fresh, stale or missing")):
        p = sub.add_parser(name, help=help_)
        p.add_argument("--profile", default=DEFAULT_PROFILE, help="profile in params.yaml (default: %(default)s)")
        p.add_argument("--params", default="params.yaml", type=Path, help="params file (default: %(default)s)")
        p.add_argument("--root", type=Path, help="results folder (default: results/ or results/<profile>/)")
        if name == "run":
            p.add_argument("stages", nargs="*", metavar="STAGE", help=f"any of {', '.join(runner.STAGE_ORDER)}")
            p.add_argument("--jobs", type=int, help="worker processes (overrides execution.n_jobs)")
    args = ap.parse_args(argv)
    try:
        params, resolved = load_params(args.params, args.profile)
        root = args.root or results_root(args.params, args.profile)
        if args.command == "status":
            for name, state, why in runner.status(root, resolved, params):
                print(f"{name:<9} {state:<8} {why}")
            return 0
        unknown = [s for s in args.stages if s not in runner.STAGE_ORDER]
        if unknown:
            raise PipelineError(f"unknown stage {unknown}; stages are {list(runner.STAGE_ORDER)}")
        if params.execution.backend == "dask" and params.execution.scheduler_address:
            parallel.check_scheduler(params.execution.scheduler_address)  # before any stage starts
        did = runner.run(root, params, resolved, args.stages or None, args.jobs)
        if not any(did.values()):
            print("everything is fresh: no work done")
        return 0
    except PipelineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
