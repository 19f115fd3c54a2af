# btuf's top-level tasks. `make demo` and `make test` are the README's two set-up commands.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
export PATH := $(abspath $(BIN)):$(PATH)

.PHONY: demo test test-fast fuzz bench setup system-deps clean

$(BIN)/btuf: pyproject.toml plugins/btuf-pybullet/pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]' -e plugins/btuf-pybullet
	touch $@

# Graphviz's `dot` renders pictures; Xvfb lets the tests open PyBullet's window (--gui)
# without a screen. Installed from Debian (or Homebrew) when missing.
system-deps:
	@command -v dot >/dev/null && command -v xvfb-run >/dev/null || { \
	  if command -v apt-get >/dev/null; then \
	    SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	    $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq graphviz xvfb xauth >/dev/null; \
	  elif command -v brew >/dev/null; then command -v dot >/dev/null || brew install graphviz; \
	  else echo "please install Graphviz (dot)"; exit 1; fi; }

setup: system-deps $(BIN)/btuf

# The main job: build the thesis's trees step by step and run them headless.
demo: setup
	$(MAKE) -C trees

# The whole test suite, slow real-physics tests included.
test: setup
	$(BIN)/python -m pytest -q

test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

# The fuzzing suite with many more examples than `make test` runs (minutes).
fuzz: setup
	HYPOTHESIS_PROFILE=fuzz $(BIN)/python -m pytest -q tests/test_fuzz.py

bench: setup
	$(BIN)/python bench/run.py

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache
