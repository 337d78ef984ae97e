# Synthetic study (paper Section IV-A, Figures 3-5), issue 3.
#   make synthetic        -> reports/synthetic/   (this file as is)
#   make synthetic-quick  -> build/synthetic_quick/ (the `quick:` overrides below)
# Every default (the study as published: protocol, methods, bound, sweeps, claims, with their
# meaning) is in rspose.study.config.StudyConfig; this file only overrides. The full effective
# configuration: python scripts/synthetic_study.py --print-config [--quick]
# Changing anything under `protocol`, `methods`, `bound` or `sweeps` starts a new
# work directory (results are cached per chunk, keyed by a hash of those sections).

quick:                       # make synthetic-quick (part of make test)
  trials: 2
  block_size: 2
  bound: {draws_per_trial: 10}
