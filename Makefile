# bodyschema: every target sets up its own virtual environment from a fresh clone.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CORE := $(VENV)/.installed-core

.PHONY: demo test bench lint format clean yarp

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

# YARP for play, live and their tests: YARP's own source distribution on PyPI (yarp-middleware), built
# by pip with CMake. It needs ACE and SWIG (installed with apt-get when missing), a CMake policy level
# that today's CMake no longer assumes, and standard headers that YARP 3.5 forgets to include and GCC 12
# no longer pulls in. The first build takes about 8 min on 2 cores (up to 25 on a busy host); the wheel
# is kept in YARP_WHEELS, so that later installs (a fresh clone, a new venv) take seconds.
YARP_VERSION := 3.5.0
YARP_STAMP := $(VENV)/.installed-yarp
YARP_WHEELS ?= $(HOME)/.cache/bodyschema/wheels
YARP_HEADERS := utility cstdint limits iterator algorithm memory functional array cstring stdexcept mutex thread
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

yarp: $(YARP_STAMP)

$(YARP_STAMP): pyproject.toml | $(STAMP)
	@dpkg -s libace-dev swig >/dev/null 2>&1 || { $(SUDO) apt-get update -q && $(SUDO) apt-get install -y -q libace-dev swig; }
	@if ! ls $(YARP_WHEELS)/yarp_middleware-$(YARP_VERSION)-*.whl >/dev/null 2>&1; then \
	  echo "building YARP $(YARP_VERSION) into $(YARP_WHEELS) (8 min on 2 cores, up to 25 on a busy host; once)"; \
	  CMAKE_POLICY_VERSION_MINIMUM=3.5 CXXFLAGS="$(foreach h,$(YARP_HEADERS),-include $(h))" \
	    $(BIN)/pip wheel -q --no-deps -w $(YARP_WHEELS) yarp-middleware==$(YARP_VERSION); \
	fi
	$(BIN)/pip install -q --find-links $(YARP_WHEELS) -e '.[test,ray,yarp]'
	$(BIN)/python -c "import yarp; yarp.Network.init(); yarp.Network.fini()"
	touch $@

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
