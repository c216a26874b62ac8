# brickwork: `make test` and `make sim` do all the set-up on a fresh Debian machine.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup test lint sim bench clean

$(STAMP): pyproject.toml
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
		echo "installing system library libusb-1.0-0 (open3d needs it)"; \
		(apt-get install -y -q libusb-1.0-0 >/dev/null 2>&1 || \
		 (apt-get update -q >/dev/null && apt-get install -y -q libusb-1.0-0 >/dev/null)) || \
		{ echo "error: could not install libusb-1.0-0; install it with apt-get"; exit 1; }; \
	fi
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	@touch $(STAMP)

setup: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

test: lint
	$(BIN)/python -m pytest -q tests

sim: $(STAMP)
	$(BIN)/brickwork sim mission --out out/sim

bench: $(STAMP)
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b --json | tail -1; done

clean:
	rm -rf $(VENV)
