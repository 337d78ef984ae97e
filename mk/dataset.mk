# Datasets: render (scripts/make_dataset.py) and check (python -m rspose.dataset check).
# make dataset PRESET=tiny OUT=data/tiny [SEED=N] [EFFECTS="angular_velocity=0.5 ins_noise=0.1"] [TRUTH=data/tiny.truth.npz]
# PRESET is target-specific (each target that takes one names its own default), so the capability
# files do not shadow each other's defaults.
dataset dataset-check: PRESET ?= default
OUT ?= data/$(PRESET)
DATASET_ARGS = --preset $(PRESET) --out $(OUT) $(if $(SEED),--seed $(SEED)) \
	$(foreach e,$(EFFECTS),--effect $(e)) $(if $(TRUTH),--truth-out $(TRUTH))

.PHONY: dataset dataset-check bench-render render-figure

dataset: $(STAMP)  ## render a dataset: make dataset PRESET=tiny OUT=data/tiny [SEED= EFFECTS= TRUTH=]
	$(PY) scripts/make_dataset.py $(DATASET_ARGS)

dataset-check: $(STAMP)  ## validate a dataset folder: make dataset-check OUT=data/tiny
	$(PY) -m rspose.dataset check $(OUT)

bench-render: $(STAMP)  ## full-resolution render time per frame and SIFT features per frame
	$(PY) scripts/bench_render.py

render-figure: $(STAMP)  ## build/render/rs_vs_gs.png: one frame with rolling vs global shutter (for docs/rendering.md)
	$(PY) scripts/bench_render.py --frames 1 --figure build/render/rs_vs_gs.png
