# Quick start: `make run` (set up, start the server) and `make test` (set up, run the tests).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: run test test-dispatch bench lint clean docker-check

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

# The figure and paper-preset tests once more under a second CPU dispatch — numba's
# generic CPU, NumPy's baseline loops only, OpenBLAS's oldest kernel of the architecture —
# so a figure pinned tighter than machines agree fails here first (docs/conventions.md).
NPY_DISPATCHED = from numpy._core._multiarray_umath import __cpu_dispatch__ as d, \
	__cpu_features__ as f; print(' '.join(k for k in d if f.get(k)))
test-dispatch: $(STAMP)
	NUMBA_CPU_NAME=generic \
	NPY_DISABLE_CPU_FEATURES="$$($(PY) -c "$(NPY_DISPATCHED)")" \
	OPENBLAS_CORETYPE=$$(case $$(uname -m) in aarch64) echo ARMV8;; *) echo Prescott;; esac) \
	$(PY) -m pytest tests/test_documented_figures.py tests/test_paper_presets.py \
		-n auto --dist loadfile -p no:cacheprovider

bench: $(STAMP)
	$(VENV)/bin/flycore bench --convergence

docker-check:  ## build the Dockerfile in a debootstrapped bookworm root and serve (root; minutes)
	$(PYTHON) .ci/docker_check.py

lint: $(STAMP)
	$(VENV)/bin/ruff check flycore tests benchmarks server examples

clean:
	rm -rf $(VENV) out .pytest_cache
