# topomap — `make demo` and `make test` work on a fresh clone.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
TSTAMP  := $(VENV)/.installed-test
DEMO    := demo
MAP     := maps/synth_000.yaml
TRAIN   := build/train/.done

.PHONY: demo test test-nojit wheel wheel-check bench model model-laser model-180 maps clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e .
	$(BIN)/python -m compileall -q topomap  # bytecode, as a wheel install writes it (even with PYTHONDONTWRITEBYTECODE set)
	touch $@

$(TSTAMP): $(STAMP)
	$(BIN)/pip install -q -e '.[test]'
	touch $@

demo: $(STAMP)
	mkdir -p $(DEMO)
	$(BIN)/topomap info $(MAP)
	$(BIN)/topomap build $(MAP) -o $(DEMO)/synth_000.graphml --overlay $(DEMO)/synth_000_overlay.png \
		--labels $(DEMO)/synth_000_labels.png --segments $(DEMO)/synth_000_segments.png --overwrite
	@echo "wrote $(DEMO)/synth_000.graphml and $(DEMO)/synth_000_overlay.png"

test: $(TSTAMP)
	$(BIN)/python -m pytest -q tests

# The clean install: the wheel in dist/, then (also part of `make test`) the wheel installed
# into a fresh venv and run from another folder, with nothing read from the source tree.
wheel: $(STAMP)
	$(BIN)/pip wheel . --no-deps -w dist

wheel-check: $(TSTAMP)
	$(BIN)/python -m pytest -q tests/test_wheel.py

# Kernel bodies run as plain Python: slow, but it measures what the tests reach inside them.
test-nojit: $(TSTAMP)
	NUMBA_DISABLE_JIT=1 $(BIN)/python -m pytest -q tests -x -k "not slow"

# Long: the first run on a clean numba cache (against the commit before the compile-time work),
# speed (ray casting, features, training, the largest map, warm builds against the baseline
# commit in the same run: benchmarks/speed.py), accuracy on the shared
# benchmark maps (leave-one-map-out, segmentation, rotated and resampled maps, HMM), the raw SLAM
# maps' graphs (issue 16), 10,000 property examples per loader, batches, the real laser logs
# (Freiburg 079 place labels, log reading speed), simulated sensor realism and what a cold build compiles.
bench: $(TSTAMP) $(TRAIN)
	$(BIN)/python benchmarks/first_run.py
	$(BIN)/python benchmarks/raycast.py
	$(BIN)/python benchmarks/features.py
	$(BIN)/python benchmarks/training.py
	$(BIN)/python benchmarks/large.py
	$(BIN)/python benchmarks/speed.py
	$(BIN)/python benchmarks/segmentation.py
	$(BIN)/python benchmarks/invariance.py
	$(BIN)/python benchmarks/realmaps.py
	$(BIN)/python benchmarks/real_rates.py topomap/data/default_model.json
	$(BIN)/python benchmarks/plans.py
	$(BIN)/python benchmarks/loo.py --save-models build/loo
	$(BIN)/python benchmarks/loo.py --extra '$(dir $(TRAIN))*_labels.png'
	$(BIN)/python benchmarks/hmm.py --models build/loo
	$(BIN)/python benchmarks/hmm.py --model default
	$(BIN)/python benchmarks/properties.py
	$(BIN)/python benchmarks/batch.py
	$(BIN)/python benchmarks/freiburg79.py
	$(BIN)/python benchmarks/logs.py
	$(BIN)/python benchmarks/sensor.py
	NUMBA_CACHE_DIR=$$(mktemp -d) $(BIN)/python benchmarks/compile_events.py

# The 96 synthetic buildings of the two laser models (also extra training maps in make bench);
# the default model's are these kinds plus polyrings and passages (build/train_default, below).
$(TRAIN): $(STAMP) topomap/synth.py
	rm -rf $(dir $@)
	$(BIN)/topomap synth -o $(dir $@) --count 96 --seed 2026
	touch $@

# The shipped default model: synthetic buildings only, reproducible from the seed. It serves the
# exact 360° scans that build casts in a map (and track on a poses CSV). Its buildings add ring
# corridors around polygon cores and doorless passages (issue 19) to $(TRAIN)'s kinds; its
# region step learns from the regions of all 96 buildings (two cross-fitted halves) and is
# the mean of 25 boosts of 30 rounds, each on a bootstrap resample of the buildings.
model: $(STAMP)
	rm -rf build/train_default
	$(BIN)/topomap synth -o build/train_default --count 96 --seed 2026 --kinds all,polyring --passage-prob 0.35
	$(BIN)/topomap train build/train_default/*_labels.png -o topomap/data/default_model.json --overwrite \
		--set training.n_samples=150000 --set training.noise_std_m=0.03 \
		--set training.sampling=equal --set boosting.order_rate=samples \
		--set region_classes.n_bags=25 --set region_classes.n_rounds=30

# The shipped real-laser 360° model (topomap track picks it for recorded scans: a 360° log, or a
# partial one completed from the map): the same buildings, scans with the realism of the 180°
# model's laser (3 cm noise, 2 % dropouts, 5 % short returns of mean 1.5 m); no region step
# (that is build's, which casts exact scans).
model-laser: $(STAMP) $(TRAIN)
	$(BIN)/topomap train build/train/*_labels.png -o topomap/data/default_model_laser.json --overwrite \
		--set training.n_samples=150000 --set training.noise_std_m=0.03 \
		--set training.sampling=equal --set boosting.order_rate=samples --set region_classes.train=false \
		--set training.dropout_prob=0.02 --set training.short_return_prob=0.05 \
		--set training.short_return_mean_m=1.5

# The shipped 180° front-laser model (topomap track picks it for a 180° log with
# --no-complete-from-map): the same synthetic buildings, scans of a 180° front laser at 1°
# (181 beams) at random headings, with the realism of a SICK LMS-class laser in an office:
# 3 cm range noise, 2 % dropouts, 5 % short returns (people, clutter; mean 1.5 m).
model-180: $(STAMP) $(TRAIN)
	$(BIN)/topomap train build/train/*_labels.png -o topomap/data/default_model_180.json --overwrite \
		--set training.n_samples=150000 --set training.noise_std_m=0.03 \
		--set training.sampling=equal --set boosting.order_rate=samples \
		--set sensor.fov_deg=180 --set training.dropout_prob=0.02 \
		--set training.short_return_prob=0.05 --set training.short_return_mean_m=1.5

# The example maps in maps/ (small: 0.1 m, at most ~25 m across).
maps: $(STAMP)
	rm -rf maps && $(BIN)/topomap synth -o maps --count 3 --seed 7 --max-extent-m 25 --resolution 0.1

clean:
	rm -rf $(DEMO) build dist .pytest_cache
