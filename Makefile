# granflow: two commands on a fresh machine.
#   make demo   install into .venv and reproduce the paper's figures quickly
#   make test   install into .venv (with test extras) and run the tests
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test validate bench lint format clean install

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,sweep]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/granflow reproduce all --quick -o runs/reproduce-quick
	@echo "figures: runs/reproduce-quick/fig*.png (.pdf, .nc); scorecard: runs/reproduce-quick/reproduction.md"

test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

validate: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

bench: $(STAMP)
	$(BIN)/granflow bench

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

format: $(STAMP)
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
