PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DATA ?= $(if $(ARTUV_BENCH_DATA),$(ARTUV_BENCH_DATA),$(abspath ../shared/data))
export ARTUV_BENCH_DATA := $(if $(wildcard $(DATA)),$(DATA),)

.PHONY: venv demo test test-corpus bench clean leaderboards

venv: $(STAMP)

$(STAMP): pyproject.toml requirements.lock requirements-nodeps.lock
	@command -v $(PY) >/dev/null || { echo "need $(PY)"; exit 1; }
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.lock
	$(BIN)/pip install --quiet --no-deps -r requirements-nodeps.lock
	$(BIN)/pip install --quiet --no-deps -e .
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/artuv-bench curate --out runs/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q --durations=15

# Checks over the whole shared corpus (minutes each): not part of make test.
test-corpus: $(STAMP)
	$(BIN)/python -m pytest -q -m corpus

# Every speed benchmark; each rewrites its own section of docs/performance.md (scaling: docs/scaling.md)
# with ratios measured within its run. bench_speedup and bench_filter run the baseline commit (da4f01a)
# from a git worktree / archive beside this code.
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_speedup.py --write docs/performance.md --keep-new runs/bench-speedup
	$(BIN)/python benchmarks/bench_unwrap_stage.py runs/bench-speedup/base runs/bench-speedup/realistic --write docs/performance.md
	$(BIN)/python benchmarks/bench_filter.py --write docs/performance.md
	$(BIN)/python benchmarks/bench_parse.py --write docs/performance.md
	$(BIN)/python benchmarks/bench_curate.py
	$(BIN)/python benchmarks/bench_score.py --write docs/performance.md
	$(BIN)/python benchmarks/bench_evaluate.py --run --write docs/performance.md
	$(BIN)/python benchmarks/bench_artuv.py --write docs/performance.md
	$(BIN)/python benchmarks/bench_scaling.py

clean:
	rm -rf runs .pytest_cache

METHODS := xatlas uvatlas partuv blender-smart blender-angle blender-conformal blender-minstretch igl-lscm igl-slim meshlab-voronoi
EVAL := $(BIN)/artuv-bench evaluate --out results --jobs 2 --quiet

PROVIDERS := xatlas blender-smart vsa seamgpt

# Every built-in method on the three benchmarks over the data root, the seam providers on the two
# with artist seams, then the published tables (and leaderboards/seams.md).
# Failures of a method on a mesh are results (failure rows), not errors of this target.
# meshlab-voronoi runs last, with a 300 s timeout on fam and 30 s on artuv and artuv-real: where it
# finishes it takes 0.5-3.2 s, but on most base meshes it hangs (20 of the first 23 artuv meshes had
# not finished after 120 s, the timeout those 23 ran with); a timeout is a failure row, so the table
# says so, and every other row is computed before it.
leaderboards: $(STAMP)
	@test -n "$(ARTUV_BENCH_DATA)" || { echo "set ARTUV_BENCH_DATA (or run artuv-bench download all)"; exit 1; }
	for m in $(filter-out meshlab-voronoi,$(METHODS)); do $(EVAL) --method $$m --benchmark fam || true; done
	for b in artuv artuv-real; do \
	  for m in $(filter-out meshlab-voronoi,$(METHODS)) artist artuv; do $(EVAL) --method $$m --benchmark $$b || true; done; \
	  for p in $(PROVIDERS); do $(EVAL) --method seams:$$p --benchmark $$b || true; done; \
	done
	$(EVAL) --method artuv --benchmark fam || true      # the full pipeline: SeamGPT seams, Minimum Stretch, the network
	for s in xatlas vsa; do $(EVAL) --method artuv --benchmark fam --seams $$s || true; done   # the network apart from the seams
	for b in artuv artuv-real; do $(EVAL) --method meshlab-voronoi --benchmark $$b --timeout 30 || true; done
	$(EVAL) --method meshlab-voronoi --benchmark fam --timeout 300 || true   # last: minutes per mesh
	$(BIN)/artuv-bench leaderboard --results results --out leaderboards
