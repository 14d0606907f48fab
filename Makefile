# Two commands do all the set-up on a fresh clone: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MPLBACKEND := Agg
# Multithreaded OpenBLAS is 10x slower than one thread on the small matrices of the online
# filter when the cores are shared (measured); the project runs BLAS single-threaded.
export OPENBLAS_NUM_THREADS := 1

.PHONY: venv test test-slow test-faults lint demo bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -m "not slow and not faults" -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow -q

test-faults: $(STAMP)
	$(BIN)/python -m pytest -m faults -q

lint: $(STAMP)
	$(BIN)/ruff check .

demo: $(STAMP)
	$(BIN)/pipcosim demo --out out/demo

bench: $(STAMP)
	$(BIN)/pipcosim bench --out out/bench

clean:
	rm -rf out build .pytest_cache
