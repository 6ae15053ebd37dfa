# The two commands of the README: `make demo` and `make test`. Both set everything up.
VENV   ?= .venv
PYTHON ?= python3
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed
# CPU build, found on local disk here; a plain `torch` requirement would pull a multi-GB CUDA build.
TORCH_VERSION ?= 2.13.0

.PHONY: install demo test lint format bench check-extras wheel-check docs docs-check docs-site

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==$(TORCH_VERSION)
	$(BIN)/python -m pip install -q -e '.[learn,ray,dev,bench,mcap,video,docs]'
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

# The optional tools the suite exercises (OMPL reference planner, MCAP writer, ffmpeg for MP4): their
# tests skip without them, so here a missing one is an error rather than a silent skip.
check-extras: install
	$(BIN)/python -c "import ompl, mcap_ros2, imageio_ffmpeg"

test: lint check-extras
	MPLBACKEND=Agg $(BIN)/python -m pytest -q

# `pip wheel .`, then the wheel alone (dependencies borrowed from $(VENV), see .ci/check_wheel.py) in a
# fresh venv must run `lrmpc demo --mcap` from an empty directory.
WHEEL_DIR ?= build/wheel-check
wheel-check: install
	rm -rf $(WHEEL_DIR)
	$(BIN)/python -m pip wheel -q --no-deps -w $(WHEEL_DIR) .
	$(BIN)/python .ci/check_wheel.py $(WHEEL_DIR)/lrmpc-*.whl

bench: install
	$(BIN)/python benchmarks/sim_step_speed.py

# Every results block of the README, docs/ and the model cards (`<!-- results: ... -->`) rendered from the
# committed records under docs/results/; docs-check renders in memory and fails naming any block that
# differs, then builds the site in strict mode (a broken link or a page missing from the nav fails).
docs: install
	$(BIN)/lrmpc docs render

docs-check: install
	$(BIN)/lrmpc docs render --check
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict  # not --quiet: it hides the warnings that --strict fails on

docs-site: install
	$(BIN)/mkdocs serve
