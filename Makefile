# Set-up and main jobs. Each target creates the local virtual environment .venv on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench bench-quick reproduce clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,maps]'
	touch $(STAMP)

## demo: plan the bundled tight-passage example, write results/demo-plan.json and a figure
demo: $(STAMP)
	@mkdir -p results
	$(BIN)/busplan plan examples/tight_passage.toml -o results/demo-plan.json --plot results/demo-plan.png

## lint: ruff and mypy
lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy

## test: lint, type-check, then the whole test suite (fails if no test ran)
test: lint
	$(BIN)/pytest

## reproduce: the paper's four results → results/ (results.json, table.md, figures)
reproduce: $(STAMP)
	$(BIN)/busplan reproduce --out results

## bench: safety/conservativeness and speed of every body model → results/bench.json, docs/benchmarks.md
bench: $(STAMP)
	$(BIN)/busplan bench --out results

## bench-quick: the same in under a minute (smoke run)
bench-quick: $(STAMP)
	$(BIN)/busplan bench --quick --out results

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
