# Two commands do everything: `make run` (the whole study) and `make test` (the test suite).
# Both build .venv from environment.lock when it is missing or older than the lock.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
CORES ?= 2
PROFILE ?=
export NUMBA_CACHE_DIR := $(CURDIR)/.numba_cache
export MPLBACKEND := Agg
export PATH := $(CURDIR)/$(BIN):$(PATH)

.PHONY: run test lint venv dry-run fidelity alpha-sweep clean-results test-slurm bench report

venv: $(VENV)/.installed

# pip byte-compiles every file it installs, one at a time (the packages' own test suites
# included: a third of the files); compileall does the same for all but those test folders on
# $(CORES) processes. Fresh install on the study's 2-core machine (2026-12-20): 59.5 s before,
# about 35 s so. The package's own sources are compiled too, so that a job started with
# PYTHONDONTWRITEBYTECODE set still finds them compiled.
$(VENV)/.installed: environment.lock pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=24"
	$(BIN)/python -m pip install --quiet --no-compile --require-hashes -r environment.lock
	$(BIN)/python -m pip install --quiet --no-compile --no-deps --no-build-isolation -e .
	$(BIN)/python -m compileall -q -j $(CORES) -x '/tests?/' \
	  "$$($(BIN)/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')" src
	touch $@

run: venv
	$(BIN)/snakemake -c$(CORES) $(if $(PROFILE),--configfile config/profiles/$(PROFILE).yaml,)

# The HTML report of the finished run (figures, tables, crack-growth movies, provenance).
report: venv
	$(BIN)/snakemake --report results/report.html $(if $(PROFILE),--configfile config/profiles/$(PROFILE).yaml,)

dry-run: venv
	$(BIN)/snakemake -n -c$(CORES) $(if $(PROFILE),--configfile config/profiles/$(PROFILE).yaml,)

test: venv
	$(BIN)/python -m pytest -n 2 --dist loadgroup -q

lint: venv
	$(BIN)/ruff check src tests benchmarks

fidelity: venv
	$(BIN)/snakemake -c$(CORES) fidelity

# The weakening-factor sweep (ablation.alpha_sweep): its runs, table and figure only.
alpha-sweep: venv
	$(BIN)/snakemake -c$(CORES) alpha_sweep $(if $(PROFILE),--configfile config/profiles/$(PROFILE).yaml,)

bench: venv
	$(BIN)/python benchmarks/dem_throughput.py

clean-results:
	rm -rf results logs

# A real single-node Slurm on localhost runs a workflow target through the executor and compares
# its results with a local run (docs/slurm.md). SLURM_MODE=toy (default) or workflow.
SLURM_MODE ?= toy
SLURM_TARGETS ?=
test-slurm: venv
	$(BIN)/python -m pip install --quiet --require-hashes -r environment-slurm.lock
	EGBM_TEST_SLURM=1 EGBM_SLURM_MODE=$(SLURM_MODE) EGBM_SLURM_TARGETS="$(SLURM_TARGETS)" \
	  $(BIN)/python -m pytest tests/slurm/test_slurm_cluster.py -q
