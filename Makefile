# Two commands set everything up on a fresh machine: `make run` and `make test`.
# Both install the package and its test tools into .venv/ at the versions in constraints.txt (the lock of
# what the tests passed with); the commands then live in .venv/bin/ (collision-testbed, rerun, python).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-fast lint lock clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --constraint constraints.txt --upgrade pip
	$(BIN)/python -m pip install --quiet --constraint constraints.txt -e '.[dev]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/collision-testbed run

# The tests run on two workers (pytest-xdist; a module's tests stay on one, so its fixtures run once).
# `make test WORKERS=0` runs them in this process; a single test runs faster with `.venv/bin/python -m pytest`.
WORKERS ?= 2
XDIST := $(if $(filter 0,$(WORKERS)),,-n $(WORKERS) --dist loadscope)

test: $(STAMP)
	$(BIN)/python -m pytest $(XDIST)

# Everyday work: the tests but the slow ones (the docs' commands, the wheel, killed processes); CI runs `make test`.
test-fast: $(STAMP)
	$(BIN)/python -m pytest $(XDIST) -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# The versions installed now become the lock (run it after `make test` passed with them).
lock: $(STAMP)
	{ sed -n '1,/^# ---/p' constraints.txt; \
	  $(BIN)/python -m pip freeze --all --exclude-editable | sort -f; } > constraints.txt.new
	mv constraints.txt.new constraints.txt

clean:
	rm -rf $(VENV) runs .pytest_cache
