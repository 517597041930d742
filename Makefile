# railmoo — `make run` and `make test` are the whole Quick start.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench install clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/moo run problems/younesian2009.toml
	$(BIN)/moo show

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/moo bench problems/younesian2009.toml --memory-designs 100000
	$(BIN)/moo bench problems/younesian2009.toml --front

clean:
	rm -rf $(VENV) build *.egg-info
