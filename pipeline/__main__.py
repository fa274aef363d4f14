import os
import sys

from pipeline.engine.kernels import pinned_environment

PINNED = pinned_environment()
if any(os.environ.get(k) != v for k, v in PINNED.items()):  # they must be set before Python and torch start
    os.environ.update(PINNED)
    os.execv(sys.executable, [sys.executable, "-m", "pipeline", *sys.argv[1:]])

from pipeline.cli import main  # noqa: E402  (after the re-exec: the pins must precede the imports)

try:
    sys.exit(main())
except BrokenPipeError:  # `... | head`: the reader left; Python's documented way to exit quietly
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    sys.exit(1)
