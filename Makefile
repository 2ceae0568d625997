# Two entry points: `make demo` and `make test`. Both create .venv and install everything.
PYTHON ?= python3.11
VENV   ?= .venv
TORCH_VERSION ?= 2.13.0
PIP    := $(VENV)/bin/pip
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: venv demo test fast lint bench check-browser clean

venv: $(STAMP)

# torch is installed first and pinned, so nothing later can pull a multi-GB CUDA build.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	$(PIP) install "torch==$(TORCH_VERSION)"
	$(PIP) install -e ".[dev,cluster,tensorboard,browser]" "torch==$(TORCH_VERSION)"
	touch $(STAMP)

# The main job: the paper's study in quick form (datasets 1 and 2, PMNN/PMDRNN/linear,
# five controllers on held-out environments, figures, report) plus a Meshcat replay.
demo: $(STAMP)
	$(VENV)/bin/drake-polish reproduce --quick --out runs/demo --meshcat-html runs/demo/pmdrnn_replay.html
	@echo "report: runs/demo/report.md  (figures: runs/demo/figures/, replay: runs/demo/pmdrnn_replay.html)"

# pytest-xdist: one test process per core, each test module whole on one of them (its
# module fixtures are built once), the longest modules first (tests/conftest.py); the suite
# is mostly single-threaded closed-loop passes; the 25 slowest tests are listed at the end.
test: $(STAMP)
	$(PY) -m pytest -q -n auto --dist loadfile --no-loadscope-reorder --durations=25

# The fast subset: everything but the closed-loop and pipeline tests (marked slow).
fast: $(STAMP)
	$(PY) -m pytest -q -n auto --dist loadfile --no-loadscope-reorder -m "not slow"

# The house rules .ci/run checks before the tests (ruff: rules and line length in pyproject.toml).
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# The Meshcat replay opened in headless Chromium (tests/cli/test_replay_browser.py; also part
# of `make test` where chromium is installed, and of .ci/run, which installs it): installs
# Debian's chromium when it is missing (as root) and writes docs/replay.png, the README's picture.
check-browser: $(STAMP)
	command -v chromium >/dev/null 2>&1 || (apt-get update -q && apt-get install -y -q chromium)
	DRAKE_POLISH_REQUIRE_BROWSER=1 DRAKE_POLISH_REPLAY_PNG=docs/replay.png $(PY) -m pytest -q tests/cli/test_replay_browser.py

# The bench extra (movement_primitives, for the DMP comparison) is installed on demand; the
# reproduction wall time is read from make demo's runs/demo (reported unavailable without it).
bench: $(STAMP)
	$(PIP) install -q -e ".[bench]" "torch==$(TORCH_VERSION)"
	$(VENV)/bin/drake-polish bench --out runs/bench.json --markdown docs/performance.md --reproduction runs/demo

clean:
	rm -rf $(VENV) runs .pytest_cache
