# Two commands do all the set-up on a fresh machine with Python 3.11 and pip:
#   make demo   creates .venv if missing, installs granlmp (and builds the exact engine's compiled
#               kernels and the LAMMPS plugin by a short run of each), runs `granlmp validate`
#   make test   creates .venv if missing, installs granlmp with its test extra, runs the tests
PYTHON ?= python3
VENV ?= .venv
BIN = $(VENV)/bin

.PHONY: demo test test-slow install bench reproduce reliability-doc clean

$(BIN)/.granlmp-installed: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	# build what the first runs would: the exact engine's compiled kernels (numba's cache) and the LAMMPS
	# plugin (~/.cache/granlmp/plugins), by one short run of the demo scene on each engine
	for engine in reference lammps; do $(BIN)/granlmp run inputs/scenes/demo.toml --engine $$engine \
	  --set run.equilibration_time=1 --set run.sampling_time=10 --out $(VENV)/granlmp-warmup/$$engine \
	  --overwrite --quiet --no-figure || exit 1; done
	touch $@

install: $(BIN)/.granlmp-installed

demo: install
	$(BIN)/granlmp validate --out runs/validate

test: install
	$(BIN)/python -m pytest -q

test-slow: install
	$(BIN)/python -m pytest -q --runslow

bench: install
	$(BIN)/python benchmarks/reference.py
	$(BIN)/python benchmarks/reference.py --memory-scan
	$(BIN)/python benchmarks/lammps.py

reproduce: install
	$(BIN)/granlmp reproduce --out docs/reproduction --jobs 2

# docs/reliability.md: the reliability matrix, regenerated from tests/test_reliability.py
reliability-doc: install
	mkdir -p runs
	GRANLMP_RELIABILITY_REPORT=runs/reliability.json $(BIN)/python -m pytest -q --runslow tests/test_reliability.py tests/test_reliability_limits.py
	$(BIN)/python -m granlmp.workflows.reliability_doc runs/reliability.json > docs/reliability.md

clean:
	rm -rf runs .pytest_cache
