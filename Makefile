# Set-up and main jobs. Each target creates the local virtual environment .venv on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-latest lint lock bench bench-quick reproduce clean

LOCK   := requirements/lock.txt

# The environment is installed from the lock (exact versions, hashes checked), then busplan itself
# without resolving anything again. demo and test then compile the planner's kernels once (busplan
# warm-up; it only loads them when they are compiled already).
$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --require-hashes -r $(LOCK)
	$(BIN)/pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

## lock: re-resolve the newest versions pyproject.toml allows → requirements/lock.txt (runtime, dev, maps, survey, report, traces)
lock:
	@test -x $(BIN)/uv || { $(PYTHON) -m venv $(VENV) && $(BIN)/pip install --quiet uv; }
	$(BIN)/uv pip compile pyproject.toml --extra dev --extra maps --extra survey --extra report --extra traces --python-version 3.11 \
		--generate-hashes --custom-compile-command "make lock" --quiet -o $(LOCK)

## test-latest: the checks of `make test` with the newest versions pyproject.toml allows (drift early warning)
test-latest:
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/pip install --quiet --upgrade -e '.[dev,maps,survey,report,traces]'
	.venv-latest/bin/busplan warm-up
	.venv-latest/bin/ruff check src tests benchmarks
	.venv-latest/bin/mypy
	.venv-latest/bin/pytest

## demo: plan the bundled tight-passage example, write results/demo-plan.json and a figure
demo: $(STAMP)
	$(BIN)/busplan warm-up
	@mkdir -p results
	$(BIN)/busplan plan examples/tight_passage.toml -o results/demo-plan.json --plot results/demo-plan.png

## lint: ruff and mypy
lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy
	$(BIN)/lint-imports

## test: lint, type-check, then the whole test suite (fails if no test ran)
test: lint
	$(BIN)/busplan warm-up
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
	rm -rf $(VENV) .venv-latest .pytest_cache .mypy_cache .ruff_cache
