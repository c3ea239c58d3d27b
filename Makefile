# topomap — `make demo` and `make test` work on a fresh clone.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
TSTAMP  := $(VENV)/.installed-test
DEMO    := demo
MAP     := maps/demo_office.yaml

.PHONY: demo test test-nojit bench model clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e .
	touch $@

$(TSTAMP): $(STAMP)
	$(BIN)/pip install -q -e '.[test]'
	touch $@

demo: $(STAMP)
	mkdir -p $(DEMO)
	$(BIN)/topomap info $(MAP)
	$(BIN)/topomap build $(MAP) -o $(DEMO)/demo_office.graphml --overlay $(DEMO)/demo_office_overlay.png \
		--labels $(DEMO)/demo_office_labels.png --segments $(DEMO)/demo_office_segments.png --overwrite
	@echo "wrote $(DEMO)/demo_office.graphml and $(DEMO)/demo_office_overlay.png"

test: $(TSTAMP)
	$(BIN)/python -m pytest -q tests

# Kernel bodies run as plain Python: slow, but it measures what the tests reach inside them.
test-nojit: $(TSTAMP)
	NUMBA_DISABLE_JIT=1 $(BIN)/python -m pytest -q tests -x -k "not slow"

bench: $(TSTAMP)
	$(BIN)/python benchmarks/raycast.py
	$(BIN)/python benchmarks/features.py
	$(BIN)/python benchmarks/training.py

model: $(STAMP)
	$(BIN)/topomap synth -o build/train --count 24 --seed 2026
	$(BIN)/topomap train build/train/*_labels.png -o topomap/data/default_model.json --overwrite

clean:
	rm -rf $(DEMO) build .pytest_cache
