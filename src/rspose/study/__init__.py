"""Synthetic study of paper Section IV-A (Figures 3, 4, 5) with the Cramer-Rao accuracy limit.

Modules: :mod:`.config` (typed defaults; configs/synthetic.yaml overrides), :mod:`.protocol` (one trial),
:mod:`.crb` (the accuracy limit), :mod:`.runner` (parallel, resumable chunks),
:mod:`.summary` (medians), :mod:`.claims` (the paper's claims as rules),
:mod:`.plots` (figures laid out like the paper's).
"""

METHODS = ("gs_refined", "rs", "rs_refined")
BOUND = "crb"
METHOD_LABELS = {"gs_refined": "GS + refinement", "rs": "RS", "rs_refined": "RS + refinement",
                 BOUND: "accuracy limit (CRB)"}
