# Two commands on a fresh clone: `make demo` (the main job) and `make test` (the whole suite).
# Each creates the virtual environment in .venv on first use and installs what it needs.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed-stamp
OUT    ?= runs/demo

.PHONY: demo test lint bench clean mosquitto

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The paper's 16 vehicles: a link-sim fleet subprocess and the ground station over loopback UDP.
demo: $(STAMP)
	$(BIN)/link-demo --count 16 --seed 1 --out $(OUT) --overwrite

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

test: $(STAMP) lint mosquitto
	$(BIN)/python -m pytest

# The MQTT tests start a private broker: Debian's mosquitto, installed when missing (as root on
# a fresh CI machine, else with sudo); the TLS test makes its certificates with openssl.
mosquitto:
	@{ command -v mosquitto >/dev/null 2>&1 || test -x /usr/sbin/mosquitto; } && \
	  command -v openssl >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" -eq 0 ]; then SUDO=; else SUDO=sudo; fi; \
	  echo "installing mosquitto and openssl (the MQTT tests' broker and certificates)"; \
	  $$SUDO apt-get update -qq && \
	  $$SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
	    mosquitto openssl; }

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) runs .mypy_cache .ruff_cache .pytest_cache
