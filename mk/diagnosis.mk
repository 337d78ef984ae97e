# Sim-to-real diagnosis.
.PHONY: diagnose validate-diagnosis validate-semi-real validate-open-world validate-diagnosis-quick measure-floors measure-detector-noise measure-shake-warp measure-blur-response

diagnose: pipeline-dataset  ## diagnose the sim-to-real gap of DATASET -> reports/<name>/diagnosis.json, .pdf
	$(PY) -m pipeline.diagnose --dataset $(DATASET) --config $(CONFIG) --workers $(WORKERS) $(if $(NAME),--name $(NAME)) \
		$(if $(SCHEDULER),--scheduler $(SCHEDULER)) $(foreach s,$(SET),--set $(s)) $(_VERBOSITY)

validate-diagnosis: $(STAMP)  ## validate the diagnosis on rendered datasets with withheld effects, in [2x floor, max]
	$(PY) scripts/validate_diagnosis.py --protocol configs/validation.yaml --trials 3 --jobs $(WORKERS)

validate-semi-real: $(STAMP)  ## the diagnosis on copies of kitti-seq1 declaring a calibration off by known amounts (configs/semi_real.yaml)
	$(PY) scripts/validate_semi_real.py --jobs $(WORKERS) $(if $(DATASET_SEMI_REAL),--dataset $(DATASET_SEMI_REAL))

validate-open-world: $(STAMP)  ## the open-world round on renders: mdb-scaled magnitudes, pairs, out-of-catalogue effects (configs/open_world.yaml)
	$(PY) scripts/validate_open_world.py --jobs $(WORKERS)

measure-floors: PRESET ?= diag
measure-floors: $(STAMP)  ## a validation round uniform in the realistic ranges on PRESET: its detection_floors.csv
	$(PY) scripts/validate_diagnosis.py --mode rendered --preset $(PRESET) --trials 4 --jobs $(WORKERS) \
		--out reports/diagnosis_validation/floors_$(PRESET)

measure-detector-noise: $(STAMP)  ## the image-noise keypoint response through the pipeline (DiagnosisConfig holds it: docs/diagnosis_constants.md)
	$(PY) scripts/measure_detector_noise.py --through-pipeline build/detector_noise --levels 0 5 10 18 30 \
		--csv build/detector_noise/response.csv

measure-shake-warp: $(STAMP)  ## the keypoint noise of a shake-sheared image, on paired renders (configs/diagnosis.yaml holds it)
	$(PY) scripts/measure_shake_warp_noise.py --csv build/shake_warp/paired_renders.csv

measure-blur-response: $(STAMP)  ## the keypoint noise of a motion-blurred image, on paired renders (configs/diagnosis.yaml holds it)
	$(PY) scripts/measure_blur_response.py --csv reports/diagnosis_validation/blur_response/paired_renders.csv

validate-diagnosis-quick: $(STAMP)  ## one render-free trial for a few effects
	$(PY) scripts/validate_diagnosis.py --mode synthetic --quick --out build/diagnosis_validation_quick
