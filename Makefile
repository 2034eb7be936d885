PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DATA ?= $(if $(ARTUV_BENCH_DATA),$(ARTUV_BENCH_DATA),$(abspath ../shared/data))
export ARTUV_BENCH_DATA := $(if $(wildcard $(DATA)),$(DATA),)

.PHONY: venv demo test bench clean leaderboards

venv: $(STAMP)

$(STAMP): pyproject.toml requirements.lock
	@command -v $(PY) >/dev/null || { echo "need $(PY)"; exit 1; }
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.lock
	$(BIN)/pip install --quiet --no-deps -e .
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/artuv-bench curate --out runs/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

# Every speed benchmark; each rewrites its own section of docs/performance.md (scaling: docs/scaling.md)
# with ratios measured within its run.
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_curate.py
	$(BIN)/python benchmarks/bench_score.py --write docs/performance.md
	$(BIN)/python benchmarks/bench_evaluate.py --run --write docs/performance.md
	$(BIN)/python benchmarks/bench_artuv.py --write docs/performance.md
	$(BIN)/python benchmarks/bench_scaling.py

clean:
	rm -rf runs .pytest_cache

METHODS := xatlas blender-smart blender-angle blender-conformal blender-minstretch igl-lscm igl-slim meshlab-voronoi
EVAL := $(BIN)/artuv-bench evaluate --out results --jobs 2 --quiet

# Every built-in method on both benchmarks over the data root, then the published tables.
# Failures of a method on a mesh are results (failure rows), not errors of this target.
# meshlab-voronoi is left out on artuv: on its base meshes it ran for minutes without finishing
# (each would take the 600 s timeout: hours for 100 meshes); run it by hand with a short --timeout.
leaderboards: $(STAMP)
	@test -n "$(ARTUV_BENCH_DATA)" || { echo "set ARTUV_BENCH_DATA (or run artuv-bench download all)"; exit 1; }
	for m in $(METHODS); do $(EVAL) --method $$m --benchmark fam || true; done
	for m in $(filter-out meshlab-voronoi,$(METHODS)) artist artuv; do $(EVAL) --method $$m --benchmark artuv || true; done
	$(EVAL) --method artuv --benchmark fam || true      # the full pipeline: SeamGPT seams, Minimum Stretch, the network
	$(BIN)/python benchmarks/seam_quality.py
	$(BIN)/artuv-bench leaderboard --results results --out leaderboards
