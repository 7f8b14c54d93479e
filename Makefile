# Each target works on a fresh machine: it creates .venv and installs safex if needed.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test lint demo bench clean chromium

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

clean:
	rm -rf $(VENV) build *.egg-info platform/*.egg-info .pytest_cache
