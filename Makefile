# `make install` then `make demo` / `make test`. Every target installs what it needs first.
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
export MUJOCO_GL ?= egl

.PHONY: install test test-slow test-random lint bench demo mutation docs docs-serve clean

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	# A plain `torch` requirement would pull a multi-GB CUDA build: take the CPU wheel first.
	$(PY) -c "import torch" 2>/dev/null || $(PIP) install -q torch==2.13.0
	$(PIP) install -q -e ".[dev]"
	touch $@

install: $(VENV)/.installed

test: install
	$(PY) -m pytest -q

# Exit code 5 means "no slow tests collected", which is not a failure.
test-slow: install
	$(PY) -m pytest -q -m slow || test $$? -eq 5

# The property tests with fresh random examples (`make test` draws the same ones every run).
test-random: install
	HYPOTHESIS_PROFILE=random $(PY) -m pytest -q tests/sb3/test_properties.py

lint: install
	$(VENV)/bin/ruff check .

bench: install
	$(PY) benchmarks/env_throughput.py --steps 200
	$(PY) benchmarks/dataset_scale.py --frames 100000 --seconds 10
	$(PY) benchmarks/train_step.py --batch-sizes 64 --steps 3 --warmup 1

# Plants one-line bugs in a copy of the tree and checks the tests catch each (not in `make test`).
mutation: install
	$(PY) tests/mutation.py

demo: install
	$(PY) -m srcp_sb3 demo

# The site (docs/ + mkdocs.yml) into site/; --strict makes every warning an error.
$(VENV)/.docs-installed: pyproject.toml $(VENV)/.installed
	$(PIP) install -q -e ".[docs]"
	touch $@

docs: $(VENV)/.docs-installed
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

docs-serve: $(VENV)/.docs-installed
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs serve

clean:
	rm -rf $(VENV) build dist site *.egg-info .pytest_cache
