# btuf's top-level tasks. `make demo` and `make test` are the README's two set-up commands.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
export PATH := $(abspath $(BIN)):$(PATH)

.PHONY: demo test test-fast acceptance fuzz bench docs docs-check setup system-deps clean

# setuptools (84) says of every editable install, in a box, that folders named like the
# package shadow it, and pip (26) shows that as a warning; that note is filtered out.
$(BIN)/btuf: pyproject.toml plugins/btuf-pybullet/pyproject.toml
	@echo "btuf setup: creating the virtual environment $(VENV)"
	@$(PYTHON) -m venv $(VENV)
	@echo "btuf setup: updating pip"
	@$(BIN)/python -m pip install --quiet --upgrade pip
	@echo "btuf setup: installing btuf, btuf-pybullet and the test tools (PyBullet's wheel is large: a minute or two)"
	@PYTHONWARNINGS="$${PYTHONWARNINGS:+$$PYTHONWARNINGS,}ignore:Editable installation" \
	  $(BIN)/python -m pip install --quiet -e '.[test]' -e plugins/btuf-pybullet
	@touch $@
	@echo "btuf setup: done; \`source $(VENV)/bin/activate\` puts btuf on your PATH"

# Graphviz's `dot` renders pictures; Xvfb lets the tests open PyBullet's window (--gui)
# without a screen. Installed from Debian (or Homebrew) when missing.
system-deps:
	@command -v dot >/dev/null && command -v xvfb-run >/dev/null && $(PYTHON) -c "import ensurepip, venv" 2>/dev/null || { \
	  echo "btuf setup: installing system packages (Graphviz, Xvfb, python3-venv)"; \
	  if command -v apt-get >/dev/null; then \
	    SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	    VENV_PKG=$$($(PYTHON) -c "import ensurepip, venv" 2>/dev/null || echo python3-venv); \
	    $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq graphviz xvfb xauth $$VENV_PKG >/dev/null; \
	  elif command -v brew >/dev/null; then command -v dot >/dev/null || brew install graphviz; \
	  else echo "please install Graphviz (dot)"; exit 1; fi; }

setup: system-deps $(BIN)/btuf

# The main job: build the thesis's trees step by step and run them headless.
demo: setup
	@echo "btuf demo: building the thesis's trees step by step and running them headless (trees/)"
	@$(MAKE) --no-print-directory -C trees
	@echo "btuf demo: done; the trees, their pictures and their runs are in trees/"

# The whole test suite, slow real-physics tests included; success rates over a few episodes.
# Both cores (pytest-xdist); the slowest tests are listed at the end.
test: setup
	$(BIN)/python -m pytest -q -n 2 -m "not acceptance" --durations=15

test-fast: setup
	$(BIN)/python -m pytest -q -n 2 -m "not slow and not acceptance"

# The success rates the documents state, each over its full count of episodes (minutes).
acceptance: setup
	$(BIN)/python -m pytest -q -n 2 -m acceptance --durations=15

# The fuzzing suite with many more examples than `make test` runs (minutes).
fuzz: setup
	HYPOTHESIS_PROFILE=fuzz $(BIN)/python -m pytest -q tests/test_fuzz.py

bench: setup
	$(BIN)/python bench/run.py

# The documents' console output, numbers and pictures, made again from real runs (minutes:
# make demo and the sweeps included). docs-check writes nothing and fails when they are stale.
docs: setup
	$(BIN)/python docs/generate.py

docs-check: setup
	$(BIN)/python docs/generate.py --check

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache
