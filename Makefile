# Everything runs inside .venv, created from pyproject.toml on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export MPLBACKEND := Agg

.PHONY: all install test figures notebooks bench fuzz clean

all: test

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/python -m ipykernel install --sys-prefix --name python3 >/dev/null
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q

# Timings are of single-threaded solves: numpy's BLAS worker threads only spin on the other
# core and slow the timed thread down.
figures bench: export OPENBLAS_NUM_THREADS := 1
figures bench: export OMP_NUM_THREADS := 1

figures: $(STAMP)
	$(BIN)/python -m figures.make_all

notebooks: $(STAMP)
	$(BIN)/python -m evaluation.notebooks --in-place

bench: $(STAMP)
	$(BIN)/jerkplan bench

fuzz: $(STAMP)
	JERKPLAN_FUZZ_EXAMPLES=5000 $(BIN)/python -m pytest -q tests/test_properties.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
