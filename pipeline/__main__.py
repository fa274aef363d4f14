import os
import sys

from pipeline.engine.kernels import pinned_environment

PINNED = pinned_environment()
if any(os.environ.get(k) != v for k, v in PINNED.items()):  # they must be set before Python and torch start
    os.environ.update(PINNED)
    os.execv(sys.executable, [sys.executable, "-m", "pipeline", *sys.argv[1:]])

from pipeline.cli import main  # noqa: E402  (after the re-exec: the pins must precede the imports)

sys.exit(main())
