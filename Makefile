# Two commands on a fresh machine: `make reproduce` (the study) and `make test` (the suite).
# Both create or refresh the project's virtual environment from pyproject.toml first.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
PROFILE ?= default
# auto-sklearn 0.15 builds only on Python < 3.10: pyenv's 3.9 (see docs/protocol.md, search backends)
PY39   ?= $(shell ls -d $$HOME/.pyenv/versions/3.9*/bin/python 2>/dev/null | tail -n 1)
ASKL   := .venv-autosklearn

LOCK   := requirements.lock

.PHONY: reproduce scale robots test status clean bench autosklearn-env install lock venv-rebuild

venv-rebuild: ;

# Exact versions from the lock file, then the project itself without resolving anything again.
install: $(STAMP)

# A stale environment (a dangling link, a file, a folder whose bin/python does not run) is rebuilt:
# only the link or file itself is removed, never what a link points to.
VENV_OK := $(shell $(PY) -c 'print("ok")' 2>/dev/null)

$(STAMP): pyproject.toml $(LOCK) $(if $(VENV_OK),,venv-rebuild)
	@$(PY) -c '' 2>/dev/null || { \
	  if [ -L $(VENV) ] || [ -f $(VENV) ]; then echo "$(VENV) is a link or file without a working Python: replacing it"; rm -f $(VENV); \
	  elif [ -e $(VENV) ]; then echo "$(VENV) has no working bin/python: rebuilding it"; fi; \
	  $(PYTHON) -m venv --clear $(VENV); }
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r $(LOCK)
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

# Re-resolve pyproject.toml's ranges in a scratch environment and pin the result.
lock:
	rm -rf .venv-lock
	$(PYTHON) -m venv .venv-lock
	.venv-lock/bin/pip install --quiet --upgrade pip
	.venv-lock/bin/pip install --quiet '.[test]'
	{ echo "# Exact versions of every dependency (make lock regenerates it from pyproject.toml; make install installs from it)"; \
	  .venv-lock/bin/pip freeze --exclude-editable | grep -v '^pe-selfcollision'; } > $(LOCK)
	rm -rf .venv-lock build *.egg-info

# Each study target ends by joining the committed reports' answers in results/README.md.
reproduce: $(STAMP)
	$(PY) -m pipeline run --profile $(PROFILE)
	$(PY) -m pipeline summary

# The paper's rows at its scale (params.yaml's `scale` profile: 1M training rows) -> results/scale/report.md.
scale: $(STAMP)
	$(PY) -m pipeline run --profile scale
	$(PY) -m pipeline summary

# The study across robots (robots.yaml): the other robots' URDFs and meshes come from example-robot-data's wheel
# (in the lock file), whose ament index lies in cmeel's prefix inside site-packages.
robots: $(STAMP)
	AMENT_PREFIX_PATH="$$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/cmeel.prefix$${AMENT_PREFIX_PATH:+:$$AMENT_PREFIX_PATH}" $(PY) -m pipeline robots
	$(PY) -m pipeline summary

status: $(STAMP)
	$(PY) -m pipeline status --profile $(PROFILE)

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m pytest -q -rs -n 2 --dist loadgroup

bench: $(STAMP)
	$(PY) benchmarks/bench_labelling.py
	$(PY) benchmarks/bench_stages.py
	$(PY) benchmarks/bench_training.py
	$(PY) benchmarks/bench_batched.py
	$(PY) benchmarks/bench_exact.py
	$(PY) benchmarks/bench_broad_phase.py
	$(PY) benchmarks/bench_spheres.py
	$(PY) benchmarks/bench_compiled.py

autosklearn-env: $(ASKL)/.installed

$(ASKL)/.installed:
	@test -n "$(PY39)" || { echo "no Python 3.9 found (pyenv install 3.9); set PY39=/path/to/python3.9"; exit 2; }
	$(PY39) -m venv $(ASKL)
	$(ASKL)/bin/pip install --quiet --upgrade pip "setuptools<70" wheel
	$(ASKL)/bin/pip install --quiet "auto-sklearn==0.15.0" "numpy<1.24" "scipy<1.11"
	touch $@

# Removes every stage's artefacts and caches; keeps the committed reports (results/README.md, the default profile's, results/scale/'s and results/robots/).
clean:
	find results -mindepth 1 -maxdepth 1 ! -name report ! -name report.md ! -name README.md ! -name robots ! -name scale -exec rm -rf {} +
	[ ! -d results/scale ] || find results/scale -mindepth 1 -maxdepth 1 ! -name report ! -name report.md -exec rm -rf {} +
	rm -rf .pytest_cache
