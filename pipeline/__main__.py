import os
import sys

if os.environ.get("PYTHONHASHSEED") != "0":
    # SMAC's proposals follow the iteration order of sets of strings, which Python salts per process:
    # with the salt fixed (and inherited by every worker) a trial-budgeted search repeats exactly.
    os.environ["PYTHONHASHSEED"] = "0"
    os.execv(sys.executable, [sys.executable, "-m", "pipeline", *sys.argv[1:]])

from pipeline.cli import main  # noqa: E402  (after the re-exec: nothing is imported twice)

sys.exit(main())
