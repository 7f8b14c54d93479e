# Each target works on a fresh machine: it creates .venv and installs safex if needed.
# Python 3.11 (the default, .venv), 3.12 or 3.13 (`make test-fast PYTHON=python3.13`: its own
# .venv-python3.13). pyenv's shims expose only the selected version, so a pyenv install of
# the asked one is preferred to whatever PATH has under that name.
PYTHON ?= python3.11
PYTHON_BIN := $(or $(firstword $(wildcard $(HOME)/.pyenv/versions/$(patsubst python%,%,$(PYTHON)).*/bin/python)),$(PYTHON))
VENV := $(if $(filter python3.11,$(PYTHON)),.venv,.venv-$(PYTHON))
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test test-fast lint demo bench bench-reference clean chromium

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON_BIN) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev]"
	@touch $(STAMP)

install: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check platform tests benchmarks

# Headless browser for the dashboard render test: Debian's package, not Playwright's download.
chromium:
	command -v chromium || (apt-get update && apt-get install -y chromium) || echo "chromium could not be installed: the dashboard browser test will fail"

# Headless OpenGL for env rendering (safex.envs.render, tests/envs/test_render.py): Mesa's
# EGL with its software driver (llvmpipe, no GPU or display needed) and OSMesa, the fallback.
# Without them the render tests fail (they do not skip).
GL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libgles2 libosmesa6
.PHONY: gl
gl:
	dpkg -s $(GL_PACKAGES) >/dev/null 2>&1 || (apt-get update && apt-get install -y --no-install-recommends $(GL_PACKAGES)) || echo "the OpenGL libraries ($(GL_PACKAGES)) could not be installed: the render tests will fail"

# Test processes (pytest-xdist): each takes whole files, fast tiers first, so a file's
# module fixtures (a shared Ray, a shared cluster) stay in one process. TEST_WORKERS=0 runs
# the suite serially in this process.
TEST_WORKERS ?= 2
XDIST := $(if $(filter 0,$(TEST_WORKERS)),-p no:xdist,-n $(TEST_WORKERS) --dist loadfile)

# The whole suite, fast tiers first (tests/conftest.py): unit, envs, integration,
# distributed, learning. CI runs this.
test: $(STAMP) chromium gl
	$(BIN)/ruff check platform tests benchmarks
	$(BIN)/python -m pytest -q $(XDIST) --durations=30

# The edit-test loop: unit and envs (no Ray, no training) without their few `slow` tests
# (statistics against the original suite, the browser render): about 1 minute on 2 cores.
test-fast: $(STAMP) gl
	$(BIN)/ruff check platform tests benchmarks
	$(BIN)/python -m pytest -q $(XDIST) -m "(unit or envs) and not slow" --durations=10

# The documentation site (mkdocs.yml, docs/) into site/; --strict fails on a broken link
# between pages, a missing anchor or a page left out of the nav (tests/unit/test_docs.py too).
.PHONY: docs
docs: $(STAMP)
	$(BIN)/python -m mkdocs build --strict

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

# OmniSafe 0.5.0 (PPOLag) timed beside safex's ppo_lagrangian. Its own Python 3.10 venv:
# omnisafe resolves safety-gymnasium 0.4.1, which pins mujoco 2.3.0 and pygame 2.1.0, neither
# with a Python 3.11 wheel (pygame's source build fails without SDL2). PyPI's only torch for
# 3.10 is the CUDA build (with its nvidia-* wheels the venv is ~5.3 GB; it runs on the CPU):
# torch==2.13.0 as safex's, numpy<2 for pandas 2.0.3 (omnisafe's pin). Every version is in
# benchmarks/omnisafe-requirements.txt. ~13 min to build once; never built by `make test`.
OS_VENV := .venv-omnisafe
.PHONY: bench-omnisafe-venv bench-omnisafe
$(OS_VENV)/.installed: benchmarks/omnisafe-requirements.txt
	@test -x $(OS_VENV)/bin/python || $(SG_PYTHON) -m venv $(OS_VENV)
	nice -n 10 $(OS_VENV)/bin/pip install --quiet -r benchmarks/omnisafe-requirements.txt
	@touch $@

bench-omnisafe-venv: $(OS_VENV)/.installed

# ~9 min on 2 cores; writes benchmarks/results/vs_omnisafe_timing.{json,md}. QUICK=1: a
# 2,048-step check that both sides run (results to a temp file).
bench-omnisafe: $(STAMP) $(OS_VENV)/.installed
	nice -n 5 $(BIN)/python benchmarks/vs_omnisafe.py --omnisafe-python $(OS_VENV)/bin/python $(if $(QUICK),--quick)

# The ORIGINAL Safety Gym (Python 3.8, mujoco-py, gym 0.15, numpy 1.23) in its own venv, for
# the original:ENV bridge (safex.envs.external), `make test-original` and `make bench-original`;
# ~1.5 min once, then a stamp.
ORIG_SG_SETUP ?= $(firstword $(wildcard ../shared/reference/original-safety-gym/setup.sh) /work/shared/reference/original-safety-gym/setup.sh)
ORIG_VENV := .venv-orig
.PHONY: original-sg
$(ORIG_VENV)/.installed:
	bash $(ORIG_SG_SETUP) $(ORIG_VENV)
	@touch $@

original-sg: $(ORIG_VENV)/.installed

# The bridge's tests against the original (skipped by `make test`, which does not need it).
.PHONY: test-original bench-original bench-original-learning
test-original: $(STAMP) $(ORIG_VENV)/.installed
	SAFEX_ORIGINAL_PYTHON=$(abspath $(ORIG_VENV))/bin/python $(BIN)/python -m pytest -q -rs tests/envs/test_external.py

# safex vs the original on all 27 envs, each side in its own processes (~35 min on 2 cores;
# QUICK=1 for 5 envs in ~5-10 min). Writes benchmarks/results/vs_original.{json,md}.
bench-original: $(STAMP) $(ORIG_VENV)/.installed
	$(BIN)/python benchmarks/vs_original_safety_gym.py --original-python $(abspath $(ORIG_VENV))/bin/python $(if $(QUICK),--quick)

# Learning fidelity: experiments/fidelity_learning.yaml (ppo, ppo_lagrangian x PointGoal1,
# PointButton1 x both suites x 2 seeds, 1M steps; ~4 h on 2 cores), then the verdict table.
bench-original-learning: $(STAMP) $(ORIG_VENV)/.installed
	SAFEX_ORIGINAL_PYTHON=$(abspath $(ORIG_VENV))/bin/python $(BIN)/python benchmarks/learning_vs_original.py --submit --out benchmarks/results/learning_vs_original.json

clean:
	rm -rf .venv .venv-python3.* $(SG_VENV) build *.egg-info platform/*.egg-info .pytest_cache
