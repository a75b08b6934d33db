# Two commands do all set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test lint bench clean-venv

$(STAMP): pyproject.toml constraints.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev]'
	@touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/visnav demo --out runs/main

test: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadgroup

# ruff, then the import-layer contracts of pyproject.toml ([tool.importlinter])
lint: $(STAMP)
	$(VENV)/bin/ruff check visnav tests benchmarks
	$(VENV)/bin/lint-imports --no-logo --no-cache

bench: $(STAMP)
	$(VENV)/bin/visnav bench env

clean-venv:
	rm -rf $(VENV)
