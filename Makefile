# The two commands of the README: `make demo` and `make test`. Both set everything up.
VENV   ?= .venv
PYTHON ?= python3
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed
# CPU build, found on local disk here; a plain `torch` requirement would pull a multi-GB CUDA build.
TORCH_VERSION ?= 2.13.0

.PHONY: install demo test lint format bench

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==$(TORCH_VERSION)
	$(BIN)/python -m pip install -q -e '.[learn,ray,dev]'
	touch $(STAMP)

install: $(STAMP)

demo: install
	$(BIN)/lrmpc demo

lint: install
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

format: install
	$(BIN)/ruff check --fix src tests benchmarks
	$(BIN)/ruff format src tests benchmarks

test: lint
	MPLBACKEND=Agg $(BIN)/python -m pytest -q

bench: install
	$(BIN)/python benchmarks/sim_step_speed.py
