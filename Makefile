# Each target works on a fresh machine: it creates .venv and installs safex if needed.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test lint demo bench bench-reference clean chromium

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev]"
	@touch $(STAMP)

install: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check platform tests benchmarks

# Headless browser for the dashboard render test: Debian's package, not Playwright's download.
chromium:
	command -v chromium || (apt-get update && apt-get install -y chromium) || echo "chromium could not be installed: the browser test will be skipped"

test: $(STAMP) chromium
	$(BIN)/ruff check platform tests benchmarks
	$(BIN)/python -m pytest -q

demo: $(STAMP)
	$(BIN)/safex submit experiments/quickstart.yaml

bench: $(STAMP)
	$(BIN)/python benchmarks/env_throughput.py

# Safety-Gymnasium 1.0.0 measured beside safex. It pins gymnasium 0.28.1, mujoco 2.3.3 and
# pygame 2.1.0 (no Python 3.11 wheel), hence its own Python 3.10 venv.
SG_PYTHON ?= $(firstword $(wildcard $(HOME)/.pyenv/versions/3.10*/bin/python) python3.10)
SG_VENV := .venv-sg
$(SG_VENV)/.installed:
	@test -x $(SG_VENV)/bin/python || $(SG_PYTHON) -m venv $(SG_VENV)
	$(SG_VENV)/bin/pip install --quiet safety-gymnasium==1.0.0
	@touch $@

bench-reference: $(STAMP) $(SG_VENV)/.installed
	$(BIN)/python benchmarks/vs_safety_gymnasium.py --reference-python $(SG_VENV)/bin/python

clean:
	rm -rf $(VENV) $(SG_VENV) build *.egg-info platform/*.egg-info .pytest_cache
