# DexAvatar kit: the README's two commands.
#   make reproduce   every notebook on the embedded default (open model + synthetic world) -> results/
#   make test        the test suite
# Both create .venv/ from environment.txt on first use (everything the notebooks need, the video
# detection of notebook 11 included), install libosmesa6 for off-screen rendering when it is
# missing (as root; otherwise they print the command), and build or reuse the cached open body
# model.
#   make reproduce CHECK=1   also compare the fresh tables with the committed ones (cells that differ)
#   make reproduce SCHEDULER=serial|local|tcp://HOST:PORT|cluster.yaml   where the fit units run (README)
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PROFILE ?= quick
CHECK ?=
SCHEDULER ?=
STAMP := $(VENV)/.installed

.PHONY: reproduce test lint setup osmesa model detect benchmarks clean-results nbstripout lab browser

# the output-stripping git filter of notebooks/*.ipynb (.gitattributes): a notebook saved from
# JupyterLab is committed without outputs, execution counts, widget state or Lab's language_info
# additions; cell ids are kept (the committed sources' ids stay stable). The same keys are
# dexavatar/experiments/lab.py's STRIP_KEYS (the save hook of `make lab`; a test keeps them equal)
NBSTRIP_KEYS := metadata.widgets metadata.language_info.codemirror_mode metadata.language_info.file_extension \
	metadata.language_info.mimetype metadata.language_info.nbconvert_exporter \
	metadata.language_info.pygments_lexer metadata.language_info.version metadata.papermill \
	cell.metadata.papermill cell.metadata.execution cell.metadata.scrolled cell.metadata.collapsed
NBSTRIP := '$(abspath $(VENV))/bin/python' -m nbstripout --keep-id --extra-keys '$(NBSTRIP_KEYS)'

reproduce: setup osmesa model
	$(PY) -m dexavatar reproduce --profile $(PROFILE)$(if $(CHECK), --check)$(if $(SCHEDULER), --scheduler $(SCHEDULER))

# as root the browser step installs chromium, so a missing browser fails the browser test there
# (DEXAVATAR_REQUIRE_BROWSER=1) instead of skipping it; a set CI variable does the same (tests/test_browser.py)
test: setup osmesa browser model
	@if [ "$$(id -u)" = 0 ]; then export DEXAVATAR_REQUIRE_BROWSER=$${DEXAVATAR_REQUIRE_BROWSER:-1}; fi; \
		$(PY) -m pytest -q

setup: $(STAMP) nbstripout lab

# the fast lane of .ci/run (CONTRIBUTING.md): ruff on everything, ruff format and mypy on the lower
# layers (mypy's file list is in pyproject.toml)
LOWER_LAYERS := dexavatar/config.py dexavatar/paths.py dexavatar/camera.py dexavatar/staging.py \
	dexavatar/rotations.py dexavatar/body_model dexavatar/anatomy dexavatar/io
lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check $(LOWER_LAYERS)
	$(VENV)/bin/mypy

nbstripout: $(STAMP)
	@if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then \
		git config filter.nbstripout.clean "$(NBSTRIP)" && git config filter.nbstripout.smudge cat && \
		git config diff.ipynb.textconv "$(NBSTRIP) -t"; fi

# JupyterLab of the .venv: a notebook of notebooks/ saved from Lab stays its committed source
# (outputs to results/lab/NAME/), Markdown opens rendered (dexavatar/experiments/lab.py)
lab: $(STAMP)
	@$(PY) -m dexavatar.experiments.lab >/dev/null

# the browser test (tests/test_browser.py) drives the system chromium through playwright
browser:
	@if command -v chromium >/dev/null || command -v chromium-browser >/dev/null; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "installing chromium (the browser test)"; \
		apt-get install -y -qq chromium >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq chromium; }; \
	else \
		echo "NOTE: the browser test needs chromium (skipped without it, failed with CI set). Run:  sudo apt-get install -y chromium"; \
	fi

$(STAMP): environment.txt pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else "Python >= 3.10 is needed (found " + sys.version.split()[0] + "); set PYTHON=python3.11")'
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --no-deps -r environment.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $@

osmesa:
	@if ldconfig -p 2>/dev/null | grep -q 'libOSMesa\.so'; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "installing libosmesa6 (off-screen rendering)"; \
		apt-get install -y -qq libosmesa6 >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq libosmesa6; }; \
	else \
		echo "NOTE: off-screen rendering needs OSMesa. Run:  sudo apt-get install -y libosmesa6"; \
		echo "      (without it renders are skipped in tests and fail in notebooks; everything else works)"; \
	fi

# the video detection (MediaPipe Holistic, pose-format) is part of environment.txt now; kept as
# an alias for older instructions
detect: setup

model: setup
	$(PY) -m dexavatar build-model

benchmarks: setup osmesa model
	@for b in tests/benchmarks/bm_*.py; do echo "== $$b"; $(PY) $$b; done

clean-results:
	rm -rf results/*/ results/reproduce_summary.*
