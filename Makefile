# The two commands a newcomer runs: `make run` and `make test`. Each bootstraps .venv itself.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
RUN_STAMP  := $(VENV)/.installed-run
TEST_STAMP := $(VENV)/.installed-dev

.PHONY: run test bench lint clean-venv

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# Reinstall whenever pyproject.toml changes (the stamp is older than it).
$(RUN_STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e .
	touch $@

$(TEST_STAMP): pyproject.toml $(RUN_STAMP) | $(PY)
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

run: $(RUN_STAMP)
	$(PY) -m slam.run $(ARGS)

# The suite runs on TEST_JOBS processes (pytest-xdist; 0 runs them in one): CI has 2 cores.
TEST_JOBS ?= 2

test: $(TEST_STAMP)
	$(PY) -m pytest -q -n $(TEST_JOBS) $(PYTEST_ARGS)
	$(PY) -m jupytext --quiet --to ipynb notebooks/*.py
	$(PY) -m pytest -q --nbmake notebooks/*.ipynb

# Peers timed beside ours, in their own environment (never imported by the toolkit).
PEERS := benchmarks/.peers
PEERS_STAMP := $(PEERS)/.installed

$(PEERS_STAMP):
	$(PYTHON) -m venv $(PEERS)
	$(PEERS)/bin/python -m pip install --quiet ir-sim==2.12.0
	touch $@

bench: $(RUN_STAMP) $(PEERS_STAMP)
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

lint: $(TEST_STAMP)
	$(PY) -m ruff check sim navigation slam tests benchmarks notebooks
	$(PY) -m ruff format --check sim navigation slam tests benchmarks notebooks

clean-venv:
	rm -rf $(VENV)
