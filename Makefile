# rspose — the two commands: `make all` and `make test`.
# The local virtualenv (.venv) is created on first use from pyproject.toml.
SHELL := /bin/bash
PYTHON_BOOT ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export PYTHONHASHSEED := 0
export NUMBA_CACHE_DIR := $(CURDIR)/build/numba_cache
# One BLAS thread per process: parallelism comes from our worker processes; a
# multi-threaded BLAS on small matrices oversubscribes the cores (an SVD of a
# 2000 x 12 matrix measured 1.4 ms single-threaded against 200 ms with the
# default threads while other work ran).
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
export MKL_NUM_THREADS := 1

.PHONY: all test test-quick venv lock clean help

help:  ## list the targets
	@grep -hE '^[a-zA-Z0-9_-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/' | sort

venv: $(STAMP)  ## create .venv and install rspose with its dependencies

$(STAMP): pyproject.toml constraints.txt
	@test -x $(PY) || $(PYTHON_BOOT) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev]'
	@touch $(STAMP)

lock: $(STAMP)  ## rewrite constraints.txt with the exact versions installed in .venv
	@{ sed -n '1,/^[^#]/{/^#/p}' constraints.txt; $(PY) -m pip freeze --exclude-editable; } > constraints.txt.new
	@mv constraints.txt.new constraints.txt && echo "constraints.txt: $$(grep -vc '^#' constraints.txt) packages"

test: $(STAMP)  ## run the whole test suite (every capability, for real)
	$(PY) -m pytest -n 2 --dist loadgroup -q tests

test-quick: $(STAMP)  ## the quick subset (no tests marked heavy)
	$(PY) -m pytest -n 2 -q -m "not heavy" tests

clean:  ## remove build outputs (keeps .venv)
	rm -rf build

# Each capability keeps its targets in its own file.
include $(wildcard mk/*.mk)
