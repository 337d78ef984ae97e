# Synthetic study (issue 3): paper Figures 3-5 with the Cramer-Rao accuracy limit.
#   make synthetic        full study (configs/synthetic.yaml) -> reports/synthetic/ (resumable)
#   make synthetic-quick  a few trials per point -> build/synthetic_quick/ (part of make test)
#   SYNTHETIC_WORKERS=2   worker processes
SYNTHETIC_WORKERS ?= 2

.PHONY: synthetic synthetic-quick

synthetic: $(STAMP)  ## paper Fig. 3-5 + accuracy limit, 1000 trials per point -> reports/synthetic/
	$(PY) scripts/synthetic_study.py --workers $(SYNTHETIC_WORKERS) --out reports/synthetic

synthetic-quick: $(STAMP)  ## the synthetic study with a few trials per point -> build/synthetic_quick/
	$(PY) scripts/synthetic_study.py --quick --workers $(SYNTHETIC_WORKERS) --out build/synthetic_quick
