# clhbvs — every target installs what it needs into .venv/ first.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# the OpenBLAS kernels the committed run tables were computed with (tests/conftest.py: the same)
BLAS_CORE := $(shell grep -qs avx2 /proc/cpuinfo && echo Haswell)
# parallel jobs of `make sweep` and `make results`
WORKERS ?= $(shell nproc 2>/dev/null || echo 2)

.PHONY: help install lock test test-fast paper beyond sweep results bench bench-growth screenshots lint docs clean visp

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-12s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml constraints.txt
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (set PYTHON=...)"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev]'
	@touch $(STAMP)

install: $(STAMP)  ## make .venv/ and install clhbvs with the versions of constraints.txt

lock:  ## refresh constraints.txt: the newest versions pyproject.toml allows, in a fresh venv
	rm -rf .lock-venv && $(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet --upgrade pip
	.lock-venv/bin/python -m pip install --quiet -e '.[dev]'
	{ head -n 2 constraints.txt; .lock-venv/bin/python -m pip freeze --exclude-editable; } > constraints.new
	mv constraints.new constraints.txt && rm -rf .lock-venv
	@echo "constraints.txt refreshed: run make test, then commit it"

# The optional ViSP 3.5 backend (docs/visp.md): Debian's packages and a small C++ helper.
VISP_PKGS   := libvisp-core-dev libvisp-vision-dev libvisp-detection-dev g++
VISP_HELPER := $(BIN)/clhbvs-visp
SUDO        := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

visp: $(VISP_HELPER)  ## the optional ViSP 3.5 backend: Debian's libvisp packages (apt) and clhbvs-visp (≈ 1 min)
	@echo "ViSP $$(echo version | $(VISP_HELPER) | cut -d' ' -f2): $(VISP_HELPER)"

$(VISP_HELPER): clhbvs/visp/helper.cpp $(STAMP)
	@dpkg -s $(VISP_PKGS) >/dev/null 2>&1 || { echo "installing $(VISP_PKGS) (apt-get) …"; \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q --no-install-recommends $(VISP_PKGS) >/dev/null || { \
	    $(SUDO) apt-get update -q >/dev/null && \
	    DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q --no-install-recommends $(VISP_PKGS) >/dev/null; }; }
	g++ -O2 -std=c++17 -I/usr/include/$$(gcc -print-multiarch) -o $@.tmp $< \
	  -lvisp_detection -lvisp_vision -lvisp_core && mv $@.tmp $@

test: $(STAMP)  ## the whole test suite (what CI runs)
	$(BIN)/python -m pytest

test-fast: $(STAMP)  ## the unit tests only (no closed-loop runs, subprocesses, sweeps or figures)
	$(BIN)/python -m pytest -m "not system"

paper: $(STAMP)  ## run the paper experiment, draw its figures and Table I, compare with baselines
	$(BIN)/clhbvs run configs/paper.yaml | tee runs/.paper-last.txt
	$(BIN)/clhbvs plot "$$(tail -n 1 runs/.paper-last.txt)"
	$(BIN)/clhbvs compare "$$(tail -n 1 runs/.paper-last.txt)"
	@echo "paper run: $$(tail -n 1 runs/.paper-last.txt) (figures/, compare/ inside)"

beyond: $(STAMP)  ## beyond the paper: excitation window, scale recovery, bumped camera, each vs the paper's law
	@set -e; for spec in "late-excitation estimator.window=at_t_e" "scale-recovery estimator.scale_recovery=false" \
	    "camera-bump estimator.change_detection=false estimator.scale_recovery=false"; do \
	  set -- $$spec; name=$$1; shift; sets=""; for s in "$$@"; do sets="$$sets --set $$s"; done; \
	  a=$$($(BIN)/clhbvs run configs/$$name.yaml -q --no-rerun | tail -n 1); \
	  b=$$($(BIN)/clhbvs run configs/$$name.yaml -q --no-rerun $$sets | tail -n 1); \
	  $(BIN)/clhbvs compare $$a $$b --out runs/beyond/$$name; \
	done

sweep: $(STAMP)  ## the Monte-Carlo sweep (150 runs of 100 s, ≈ 6 min on 2 cores) on WORKERS workers (default: the CPUs)
	$(BIN)/clhbvs sweep configs/sweeps/monte-carlo.yaml --workers $(WORKERS)

results: $(STAMP)  ## rerun the sweeps, runs and calibrations behind the docs' results tables (hours on 2 cores: docs/usage.md's sweep-costs table; ViSP's with `make visp`; resumable) and regenerate them; prints the sweeps' wall time, every invocation added up
	@start=$$(date +%s); set -e; for f in $$($(BIN)/clhbvs results --list); do \
	  echo "== $$f"; $(BIN)/clhbvs sweep $$f --workers $(WORKERS) --no-plots > /dev/null; done; \
	$(if $(BLAS_CORE),OPENBLAS_CORETYPE=$(BLAS_CORE)) $(BIN)/clhbvs results --sweeps-dir runs/sweeps --runs --studies; \
	echo "make results: $$(( $$(date +%s) - start )) s"

bench: $(STAMP)  ## benchmarks (≈ 25 min): real-time factors, logging, tick µs, sweep, whole processes, peak memory, growth → bench.json (`clhbvs results --bench bench.json` puts it in the docs)
	$(BIN)/python -m compileall -q clhbvs  # bytecode cached, as an installed package has it
	$(BIN)/python -m clhbvs.bench

bench-growth: $(STAMP)  ## make bench's growth rows alone: wall per simulated second at 100/400/800 s (≈ 15 min) → bench-growth.json
	$(BIN)/python -m compileall -q clhbvs
	$(BIN)/python -m clhbvs.bench_growth

screenshots: $(STAMP)  ## Rerun web-viewer screenshots for docs/: every tab, and the live view 45 s into a --realtime run (needs chromium: apt-get install chromium)
	$(BIN)/clhbvs run configs/paper.yaml --runs-dir runs/screenshots -q | tee runs/.screenshot-last.txt
	$(BIN)/python -m clhbvs.report.viewer_screenshot "$$(tail -n 1 runs/.screenshot-last.txt)" --tabs --out docs/
	$(BIN)/python -m clhbvs.report.viewer_screenshot configs/paper.yaml --live 45 --size 1280x720 \
	    --out docs/rerun-live.png

lint: $(STAMP)  ## ruff (lint and format) and mypy on the package
	$(BIN)/ruff check clhbvs tests
	$(BIN)/ruff format --check clhbvs tests
	$(BIN)/mypy

docs: $(STAMP)  ## regenerate configs/schema.json and docs/configuration.md's config table from the fields
	$(BIN)/clhbvs config schema > configs/schema.json
	$(BIN)/python -c "from clhbvs.config import ExperimentConfig as E; \
	    from clhbvs.config_docs import write_config_table; write_config_table('docs/configuration.md', E)"

clean:  ## remove the virtual environment and caches (keeps runs/)
	rm -rf $(VENV) .pytest_cache .ruff_cache .mypy_cache *.egg-info
