# soilstudy: the two commands a user needs are `make study` and `make test`.
PY     ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: test paper study bench compare yade lint clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

# YADE from Debian's package, installed when it is missing.
yade:
	@command -v yade >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q yade; \
	  else \
	    echo "YADE is not installed: run 'sudo apt-get install yade' (Debian's package), then retry" >&2; exit 1; \
	  fi; }

lint: $(STAMP)
	$(BIN)/ruff check soilstudy tests yade_scripts bench

# three pytest-xdist workers on the machine's two cores: a third keeps both busy while a worker waits on
# a subprocess or its analysis (on fresh clones: 17.7 min of pytest against 19.2 with two, the same CPU
# time); the tests that share a fixture's runs stay on one. One BLAS thread per worker: the fits are
# small, and two workers' threads beside YADE's runs on two cores made the statistics 3.6 times slower
# (tests/test_sequential.py, three planted calibrations).
test: $(STAMP) yade lint
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $(BIN)/python -m pytest -q -n 3 --dist loadgroup --durations=15

paper: $(STAMP)
	$(BIN)/soilstudy paper --out results/paper

# make study [FIDELITY=smoke|standard|fine]: the whole calibration, resumable
FIDELITY ?=
study: $(STAMP) yade
	$(BIN)/soilstudy study $(if $(FIDELITY),--fidelity $(FIDELITY) --name $(FIDELITY))

clean:
	rm -rf $(VENV) $(GLVENV) .pytest_cache .ruff_cache

bench: $(STAMP) yade
	$(BIN)/python bench/bench.py $(BENCH_ARGS)


# GrainLearning 2.0.5 requires numpy < 2: it gets an environment of its own, with this package in it
# (pip then warns that pydoe asks for numpy >= 2.2.6; the designs it makes here import and run on 1.26)
GLVENV := .venv-gl
$(GLVENV)/.installed-stamp: pyproject.toml
	$(PY) -m venv $(GLVENV)
	$(GLVENV)/bin/python -m pip install -q grainlearning==2.0.5
	$(GLVENV)/bin/python -m pip install -q -e .
	$(GLVENV)/bin/python -m pip install -q "numpy<2" "pandas<3" "scipy<1.15"
	touch $@

# make compare [COMPARE_ARGS="--simulator yade --fidelity smoke"]: three calibration routes side by side;
# by default the planted soil over 10 replicates, as results/compare-planted holds them
COMPARE_ARGS ?= --replicates 10
compare: $(STAMP) $(GLVENV)/.installed-stamp
	$(BIN)/python bench/compare_routes.py $(COMPARE_ARGS)
