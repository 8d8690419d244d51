# p2ag: every target makes (and then reuses) its own virtual environment in .venv.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: help install demo test test-slow bench clean

help:
	@echo "make demo       run p2ag demo: a simulated plant, end to end (writes out/demo)"
	@echo "make test       run the test suite (slow checks skipped)"
	@echo "make test-slow  run only the slow checks"
	@echo "make bench      run the benchmarks in benchmarks/ and refresh docs/RESULTS.md"
	@echo "make install    create .venv with the pinned requirements"

$(STAMP): requirements.txt requirements-dev.txt pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements-dev.txt
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/p2ag demo --out out/demo

test: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) out .pytest_cache
