# posekit: `make demo` runs the main job, `make test` runs ruff, mypy and the whole test suite.
# Both create .venv from nothing when it is missing and reinstall when pyproject.toml or constraints.txt change.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt

.PHONY: demo test bench lint fuzz mutation clean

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

# the fuzz suite (tests/test_fuzz*.py) at 100 times the examples that `make test` runs
fuzz: $(VENV)/.installed-test
	POSEKIT_FUZZ=1 $(PY) -m pytest -q tests/test_fuzz.py tests/test_fuzz_smooth.py

# mutation testing of the core modules (mutmut 3; hours on 2 cores); writes MUTATION.md
mutation: $(VENV)/.installed-mutation
	$(PY) scripts/mutation.py

$(VENV)/.installed-mutation: pyproject.toml constraints.txt | $(PY)
	$(PIP) -e '.[test,mutation]'
	touch $@ $(VENV)/.installed-test $(VENV)/.installed-base

bench: $(VENV)/.installed-test
	$(PY) scripts/run_benchmarks.py

clean:
	rm -rf $(VENV) build dist .pytest_cache
