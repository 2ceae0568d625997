# Two entry points: `make demo` and `make test`. Both create .venv and install everything.
PYTHON ?= python3.11
VENV   ?= .venv
TORCH_VERSION ?= 2.13.0
PIP    := $(VENV)/bin/pip
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: venv demo test bench clean

venv: $(STAMP)

# torch is installed first and pinned, so nothing later can pull a multi-GB CUDA build.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	$(PIP) install "torch==$(TORCH_VERSION)"
	$(PIP) install -e ".[dev,cluster]" "torch==$(TORCH_VERSION)"
	touch $(STAMP)

# Until the reproduction lands: the best end-to-end thing that exists, the static press.
demo: $(STAMP)
	@echo "demo: pressing the felt wheel 1.25 mm into the plate (drake-polish press)"
	$(VENV)/bin/drake-polish press --depth 0.00125

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(VENV)/bin/drake-polish bench --out runs/bench.json --markdown docs/performance.md

clean:
	rm -rf $(VENV) runs .pytest_cache
