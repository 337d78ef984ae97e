# Sim-to-real diagnosis (issue 6).
.PHONY: diagnose validate-diagnosis validate-diagnosis-quick

diagnose: pipeline-dataset  ## diagnose the sim-to-real gap of DATASET -> reports/<name>/diagnosis.json, .pdf
	$(PY) -m pipeline.diagnose --dataset $(DATASET) --config $(CONFIG) --workers $(WORKERS) \
		$(if $(SCHEDULER),--scheduler $(SCHEDULER)) $(foreach s,$(SET),--set $(s))

validate-diagnosis: $(STAMP)  ## validate the diagnosis on rendered datasets with withheld effects
	$(PY) scripts/validate_diagnosis.py --mode rendered --trials 3 --jobs $(WORKERS)

validate-diagnosis-quick: $(STAMP)  ## one render-free trial for a few effects
	$(PY) scripts/validate_diagnosis.py --mode synthetic --quick --out build/diagnosis_validation_quick
