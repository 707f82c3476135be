# bodyschema: every target sets up its own virtual environment from a fresh clone.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CORE := $(VENV)/.installed-core

.PHONY: demo test bench lint format clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# The full set-up (the package, the test tools and Ray) for test, bench, lint and format.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e '.[test,ray]'
	touch $(STAMP)

# The demo needs the package alone (no test tools, no Ray): a quicker first set-up; none at all after
# the full one.
$(CORE): pyproject.toml | $(BIN)/python
	@if [ -f $(STAMP) ] && [ $(STAMP) -nt pyproject.toml ]; then :; else $(BIN)/pip install -q -e .; fi
	touch $(CORE)

demo: $(CORE)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/bodyschema demo -o runs/demo

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/pytest -q

bench: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/python benchmarks/run.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

format: $(STAMP)
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

clean:
	rm -rf $(VENV) runs build *.egg-info src/*.egg-info .pytest_cache .ruff_cache
