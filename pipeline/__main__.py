import os
import sys

from pipeline import HASH_SEED

if os.environ.get("PYTHONHASHSEED") != HASH_SEED:  # see pipeline/__init__.py
    os.environ["PYTHONHASHSEED"] = HASH_SEED
    os.execv(sys.executable, [sys.executable, "-m", "pipeline", *sys.argv[1:]])

from pipeline.cli import main

sys.exit(main())
