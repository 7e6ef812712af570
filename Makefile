# afford-logs: two commands set everything up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1

.PHONY: demo test e2e lint bench clean sysdeps chromium

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory sysdeps
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip setuptools wheel
	$(BIN)/pip install -q -e '.[dev]'
	@# byte-compiled now, as pip does for a regular install: where PYTHONDONTWRITEBYTECODE is
	@# set, every process (each CLI call, each batch worker) would compile the package again
	$(BIN)/python -m compileall -q afford_logs cli >/dev/null
	@touch $(STAMP)

# open3d loads libusb-1.0 at import time; install it when the system lacks it.
sysdeps:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then \
		echo "installing libusb-1.0-0 (needed by open3d)"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null; \
	fi

# The browser tests drive Debian's chromium (playwright's own browser download is not reachable).
chromium:
	@if ! command -v chromium >/dev/null 2>&1; then \
		echo "installing chromium (for the browser tests)"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq chromium >/dev/null; \
	fi

demo: $(STAMP)
	$(BIN)/python -m afford_logs.cli.demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

# The browser tests (also part of `make test` when chromium is present); here a missing
# browser is an error, not a skip.
e2e: $(STAMP) chromium
	AFFORD_LOGS_E2E=1 $(BIN)/python -m pytest -q -rs tests/e2e

# pip install . (not editable) into a fresh environment, then afford-logs from an empty folder
# (--version, synth recording, infer with the shipped model; no top-level `cli`). The fresh
# environment reuses this one's dependencies instead of downloading torch: see the script.
# tests/test_packaging.py runs the same check inside `make test`.
install-check: $(STAMP)
	$(BIN)/python .ci/install_check.py

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .mypy_cache
