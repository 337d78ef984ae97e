# The Streetview pipeline (issue 5): make all | features | map | match | localize | evaluate | report | table
#   DATASET=<rspose-dataset/1 folder>   (default: the embedded default dataset, rendered if missing)
#   WORKERS=2  SCHEDULER=tcp://host:port (Dask)  FORCE=1 (rerun the named stage)  CONFIG=configs/pipeline.yaml
#   SET="section.key=value ..."  (config overrides)   NAME=<run name> (default: the dataset's name)   DATASETS="<folder> <folder> ..." (for make table)
#   V=1 (debug detail, -v)   Q=1 (quiet: warnings and errors only, no progress bars, -q)
# The embedded default dataset is rendered by scripts/make_dataset.py on first use.
DEFAULT_DATASET := data/default
DATASET ?= $(DEFAULT_DATASET)
CONFIG ?= configs/pipeline.yaml
WORKERS ?= 2
SCHEDULER ?=
FORCE ?=
SET ?=
NAME ?=
V ?=
Q ?=
DATASETS ?= $(DATASET)

PIPELINE_STAGES := features map match localize evaluate report
_VERBOSITY = $(if $(filter 1 yes true,$(Q)),-q,$(if $(filter 1 yes true,$(V)),-v))
_PIPE_ARGS = --dataset $(DATASET) --config $(CONFIG) --workers $(WORKERS) $(if $(NAME),--name $(NAME)) \
	$(if $(SCHEDULER),--scheduler $(SCHEDULER)) $(foreach s,$(SET),--set $(s)) $(_VERBOSITY)
# FORCE=1 reruns the stage named on the command line (all stages for `make all FORCE=1`).
_force = $(if $(filter 1 yes true,$(FORCE)),$(if $(filter $(1) all,$(MAKECMDGOALS)),--force))

.PHONY: $(PIPELINE_STAGES) table pipeline-dataset bench-pipeline

$(DEFAULT_DATASET)/dataset.yaml: | $(STAMP)
	$(PY) scripts/make_dataset.py --preset default --out $(DEFAULT_DATASET)

pipeline-dataset: $(STAMP) $(if $(filter $(DEFAULT_DATASET),$(DATASET)),$(DEFAULT_DATASET)/dataset.yaml)

features: pipeline-dataset  ## pipeline stage 1: SIFT of every frame
	$(PY) -m pipeline.features $(_PIPE_ARGS) $(call _force,features)
map: features  ## pipeline stage 2: map from the even frames (per-scanline triangulation, COLMAP export)
	$(PY) -m pipeline.map $(_PIPE_ARGS) $(call _force,map)
match: map  ## pipeline stage 3: 2D-3D matches of the odd frames
	$(PY) -m pipeline.match $(_PIPE_ARGS) $(call _force,match)
localize: match  ## pipeline stage 4: rs, rs_refined, gs_refined for every query frame
	$(PY) -m pipeline.localize $(_PIPE_ARGS) $(call _force,localize)
evaluate: localize  ## pipeline stage 5: errors per scanline vs GPS/INS, speed error
	$(PY) -m pipeline.evaluate $(_PIPE_ARGS) $(call _force,evaluate)
report: evaluate  ## pipeline stage 6: reports/<name>/ (frames.csv, table_I.csv, report.pdf, trajectories)
	$(PY) -m pipeline.report $(_PIPE_ARGS) $(call _force,report)

all: report  ## run the whole pipeline on DATASET (default: the embedded default dataset)

table: $(STAMP)  ## one Table I over DATASETS="<folder> ..." -> reports/table_I.csv, .pdf
	$(PY) -m pipeline.table --datasets $(DATASETS) --config $(CONFIG) --workers $(WORKERS) \
		$(if $(SCHEDULER),--scheduler $(SCHEDULER)) $(foreach s,$(SET),--set $(s)) $(_VERBOSITY)

bench-pipeline: pipeline-dataset  ## time per pipeline stage on DATASET (fresh build folder)
	$(PY) scripts/bench_pipeline.py --dataset $(DATASET) --workers $(WORKERS)
