# Everything runs inside .venv, created from pyproject.toml on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export MPLBACKEND := Agg

# jerkplan's C code, built by the install step (setup.py) into problems/_native/
NATIVE_SRC   := problems/jerk_kernel.c problems/obstacle_kernel.c formulations/banded_simplex.c \
                formulations/banded_ipm.c problems/jerkplan_native.h
NATIVE_STAMP := problems/_native/.built

.PHONY: all install native test sanitize figures notebooks bench fuzz sweep clean

all: test

# the peers, oracles and Dask are tested where they install (wheels from the registry);
# without them their tests skip and say why
$(STAMP): pyproject.toml setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,peers,oracles,sweep]' || \
	  { echo "install: the optional peers/oracles/sweep extras did not install; their tests will skip"; \
	    $(BIN)/python -m pip install --quiet -e '.[test]'; }
	$(BIN)/python -m ipykernel install --sys-prefix --name python3 >/dev/null
	touch $(STAMP)

install: $(STAMP)

# After a C source or the header changed: rebuild what the install step built (only the stale
# libraries; fails if a C compiler exists and does not build them; nothing without a compiler)
$(NATIVE_STAMP): $(STAMP) $(NATIVE_SRC)
	$(BIN)/python -c 'import sys; from problems import native; sys.exit(native.main(["build"]))'
	mkdir -p $(@D) && touch $@

native: $(NATIVE_STAMP)

test: $(STAMP) $(NATIVE_STAMP)
	$(BIN)/python -m pytest -n 2 -q

# The native code built with AddressSanitizer and UBSan (into its own cache), then the solver
# tests and the native phase of a seeded fuzz of 300 problems under them, compared with HiGHS
# and PIQP (tests/test_sanitize.py; a short version runs inside make test)
sanitize: $(STAMP)
	$(BIN)/python -m tests.test_sanitize --fuzz 300

# Timings are of single-threaded solves: numpy's BLAS worker threads only spin on the other
# core and slow the timed thread down.
figures bench: export OPENBLAS_NUM_THREADS := 1
figures bench: export OMP_NUM_THREADS := 1

figures: $(STAMP)
	$(BIN)/python -m figures.make_all

notebooks: $(STAMP)
	$(BIN)/python -m evaluation.notebooks --out out/notebooks

# the paper's baselines (Gurobi's pip licence is size-limited: enough for the LP at N = 300, not for
# the QP, whose rows say "Model too large for size-limited license"; NLOPT) come
# from the package registry; without them the report says how to get them. Every configuration
# is capped (a call killed after --solve-limit, repeats stopped at --case-budget), e.g.
# make bench BENCH_ARGS="--case-budget 10 --solve-limit 60"
BENCH_ARGS ?=
bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[baselines]' || echo "bench: the baselines did not install; their rows say 'not installed'"
	$(BIN)/jerkplan bench $(BENCH_ARGS)

# 1000 generated scenarios x lp/qp/nlp on the local cores into out/sweep (a rerun resumes)
sweep: $(STAMP)
	$(BIN)/python -m evaluation.cli sweep --scenarios 1000 --seed 0 --out out/sweep

fuzz: $(STAMP)
	JERKPLAN_FUZZ_EXAMPLES=5000 $(BIN)/python -m pytest -q -n 2 tests/test_properties.py tests/test_cross_solver.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis problems/_native
