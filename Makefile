# The two commands of README.md.  Each creates .venv if missing and installs VOAR into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test

.PHONY: demo test clean browser lint

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(TEST_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test,simulate]'
	touch $@ $(STAMP)

demo: $(STAMP)
	$(BIN)/voar demo

test: $(TEST_STAMP) browser lint
	$(BIN)/python -m pytest

# Style and types: ruff's lint and format check on the code, mypy on the package (both pinned
# in the test extra, so a new release cannot fail a clean checkout).
lint: $(TEST_STAMP)
	$(BIN)/python -m ruff check voar tests benchmarks
	$(BIN)/python -m ruff format --check voar tests benchmarks
	$(BIN)/python -m mypy

# The report's browser test drives the system's Chromium (Playwright's own browser download
# needs the open internet).  Installed here when missing and this user may; else the test skips.
browser:
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || \
	{ [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } || \
	echo "Chromium is not installed (apt-get install chromium): the report's browser test will be skipped."

clean:
	rm -rf $(VENV) runs .pytest_cache
