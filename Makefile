# Every target creates the virtualenv if it is missing and installs the project into it.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-dev
BENCH_STAMP := $(VENV)/.installed-bench
DEMO_OUT ?= demo-out
PYTEST_ARGS ?= -n 2 --dist loadfile
PACKAGES := agent swarmlink auction quality mavlink_sim survey ground bounded fleetsim auctionlab pvswarm deploy

.PHONY: demo test bench lint venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[dev]'
	@touch $@

$(BENCH_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[dev,bench]'
	@touch $@

demo: $(STAMP)
	@mkdir -p $(DEMO_OUT)
	$(BIN)/pvswarm plant example fixed-tilt --out $(DEMO_OUT)/plant.geojson
	$(BIN)/pvswarm plan $(DEMO_OUT)/plant.geojson --camera thermal-640 --gsd-cm 5 \
		--out $(DEMO_OUT)/plan.geojson
	$(BIN)/pvswarm sim --drones 5 --plan $(DEMO_OUT)/plan.geojson --kill 2@0.4 --blur 3@0.3 \
		--out $(DEMO_OUT)

test: $(STAMP) lint
	@tests/system-deps.sh
	$(BIN)/python -m pytest $(PYTEST_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy $(PACKAGES)
	$(BIN)/lint-imports

bench: $(BENCH_STAMP)
	$(BIN)/python -m bench

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .mypy_cache .ruff_cache
