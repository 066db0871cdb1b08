# tandem-lift: `make demo` and `make test` are the two commands of the README.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# a PX4 SITL build for the PX4 parts of make bench (the tests find it themselves)
PX4_SITL ?= $(abspath $(wildcard ../shared/px4-sitl))

.PHONY: demo test bench results lint format clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/tandem demo --moving

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup

bench: $(STAMP)
	TANDEM_PX4_SITL=$${TANDEM_PX4_SITL:-$(PX4_SITL)} $(BIN)/python -m benchmarks
	$(BIN)/python -m sim_autopilot.bench
	$(BIN)/python -m benchmarks.fuzz --target emulator --frames 100000
	$(BIN)/python -m benchmarks.fuzz --target bridge --frames 100000
	$(BIN)/tandem netem --sweep --seeds 5 --jobs 4 --sweep-out runs/sweep-$$(date -u +%Y%m%dT%H%M%SZ)

results: $(STAMP)
	$(BIN)/python -m benchmarks.results

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) build *.egg-info
