# Two entry points on a fresh machine (see README): `make demo` and `make test`.
# Both create .venv, install torch 2.13.0 (CPU, the wheel on disk) before anything can pull
# a CUDA build, then the package; Debian packages a dependency needs come first.
VENV := .venv
PY := $(VENV)/bin/python
BASE := $(VENV)/.stamp-base
DEV := $(VENV)/.stamp-dev

.PHONY: demo test bench

$(PY):
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(BASE): pyproject.toml scripts/system_deps.sh | $(PY)
	bash scripts/system_deps.sh
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e .
	touch $@

$(DEV): $(BASE)
	bash scripts/system_deps.sh dev
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

demo: $(BASE)
	$(VENV)/bin/livehps demo --out out/demo

test: $(DEV)
	$(VENV)/bin/ruff check src tests bench
	$(VENV)/bin/ruff format --check src tests bench
	$(VENV)/bin/pytest -q

bench: $(BASE)
	for script in bench/*.py; do $(PY) $$script || exit 1; done
