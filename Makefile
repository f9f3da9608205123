# Two commands do all the set-up: `make demo` and `make test`.
# The first use creates .venv and installs exactly what requirements-dev.lock
# pins (every package, pip and the build back end included, each checked
# against its hashes), then SkyQuery itself, editable, with nothing more; the
# stamp file makes later runs reinstall nothing until the lock or
# pyproject.toml changes. `make lock` upgrades the lock (see there).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements-dev.lock
LINT_DIRS := src tests $(wildcard bench)

.PHONY: demo test lint bench format clean lock models

# --no-build-isolation: the build back end (setuptools, wheel) comes from the
# lock too, not from a fresh download. pip check fails when pyproject.toml asks
# for something the lock lacks: run `make lock UPGRADE=` then.
$(STAMP): $(LOCK) pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes -r $(LOCK)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip check
	@touch $(STAMP)

# Re-resolve pyproject.toml's ranges (with the dev extra and the build
# requirements) to the newest releases and write them, with every file's hash,
# to the lock. `make lock UPGRADE=` only adds what a changed pyproject.toml needs
# and keeps the other pins; `make lock UPGRADE="-P numpy"` upgrades one package.
# The index and find-links come from pip's configuration, not from the lock.
UPGRADE ?= --upgrade
lock: $(STAMP)
	$(BIN)/pip-compile --quiet $(UPGRADE) --generate-hashes --allow-unsafe \
		--extra dev --strip-extras --all-build-deps \
		--no-emit-index-url --no-emit-find-links --output-file $(LOCK) pyproject.toml

# The closed loop with the web UI on http://127.0.0.1:8080 until stopped;
# DEMO_HEADLESS=1 make demo runs a fixed number of rounds, prints a summary, exits 0.
demo: $(STAMP)
	$(BIN)/skyquery demo

# The demo's detectors (pedestrian, car), trained once by our own code on a simulated
# flight and cached under models/ by a key of their inputs: a second run trains nothing.
models: $(STAMP)
	$(BIN)/python -c "from skyquery.detect.demo import demo_models; \
		[print(c, d) for c, d in demo_models('models').items()]"

lint: $(STAMP)
	$(BIN)/ruff check $(LINT_DIRS)
	$(BIN)/ruff format --check $(LINT_DIRS)
	$(BIN)/mypy

test: lint
	$(BIN)/python -m pytest -q -n 2

# The general-purpose detector baseline's own environment (bench/detect.py uses it when
# present): torch 2.14.1 with torchvision, which do not import beside the main torch.
.venv-tv/.installed: bench/requirements-general.txt
	@test -x .venv-tv/bin/python || $(PY) -m venv .venv-tv
	.venv-tv/bin/python -m pip install --quiet -r bench/requirements-general.txt
	@touch .venv-tv/.installed

bench: $(STAMP)
	@for f in bench/*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

format: $(STAMP)
	$(BIN)/ruff format $(LINT_DIRS)
	$(BIN)/ruff check --fix $(LINT_DIRS)

clean:
	rm -rf $(VENV) .mypy_cache .pytest_cache .ruff_cache
