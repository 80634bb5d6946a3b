# posekit: `make demo` runs the main job, `make test` runs ruff, mypy and the whole test suite.
# Both create .venv from nothing when it is missing and reinstall when pyproject.toml or constraints.txt change.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt

.PHONY: demo test bench lint clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed-base: pyproject.toml constraints.txt | $(PY)
	$(PIP) -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml constraints.txt | $(PY)
	$(PIP) -e '.[test]'
	touch $@ $(VENV)/.installed-base

demo: $(VENV)/.installed-base
	$(VENV)/bin/posekit demo

lint: $(VENV)/.installed-test
	$(VENV)/bin/ruff check posekit tests scripts
	$(VENV)/bin/mypy posekit

test: lint
	$(PY) -m pytest -q

bench: $(VENV)/.installed-test
	$(PY) scripts/run_benchmarks.py

clean:
	rm -rf $(VENV) build dist .pytest_cache
