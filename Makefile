# depthbench: `make demo` and `make test` are all a fresh clone needs.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install test demo bench lint clean

install: $(STAMP)

# torch is pinned and installed first: that CPU build installs from local wheels in seconds,
# whereas an unpinned torch would pull a multi-gigabyte CUDA build.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install torch==2.13.0
	$(BIN)/pip install -e ".[dev]"
	touch $(STAMP)

test: install
	$(BIN)/python -m pytest

demo: install
	$(BIN)/depthbench demo

bench: install
	$(BIN)/python benchmarks/run_all.py

lint: install
	$(BIN)/ruff check depthbench tests benchmarks

clean:
	rm -rf $(VENV) build *.egg-info
