# Set-up and entry points. Every target creates .venv and installs the package when needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench sweep clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## demo: the main job — cart-pole with wall, default solver; writes results/cart-pole-wall/
demo: $(STAMP)
	$(BIN)/hydroilqr solve cart-pole-wall --verbose --output results/cart-pole-wall

## test: lint and the whole test suite
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

## bench: default solver vs the paper's algorithm, JSON lines on stdout
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_cart_pole.py

## sweep: the modulus sweep (paper Fig. 8); writes results/sweep-modulus/
sweep: $(STAMP)
	$(BIN)/hydroilqr sweep-modulus --jobs 2 --output results/sweep-modulus

clean:
	rm -rf $(VENV) results build src/*.egg-info .pytest_cache .ruff_cache
