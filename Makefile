# Quick start: `make run` (set up, start the server) and `make test` (set up, run the tests).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: run test bench lint clean docker-check

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: $(STAMP)  ## the main job: the server with the hover preset (API :8000, viewer :8080)
	$(VENV)/bin/flycore serve hover

test: $(STAMP)  ## the suite in parallel, then the system tier (tests/conftest.py)
	$(PY) -m pytest -m "not system" -n auto --dist loadfile
	$(PY) -m pytest -m system

bench: $(STAMP)
	$(VENV)/bin/flycore bench --convergence

docker-check:  ## build the Dockerfile in a debootstrapped bookworm root and serve (root; minutes)
	$(PYTHON) .ci/docker_check.py

lint: $(STAMP)
	$(VENV)/bin/ruff check flycore tests benchmarks server examples

clean:
	rm -rf $(VENV) out .pytest_cache
