"""Synthetic study of paper Section IV-A (Figures 3, 4, 5) with the Cramer-Rao accuracy limit.

Modules: :mod:`.config` (typed defaults; configs/synthetic.yaml overrides), :mod:`.protocol` (one trial),
:mod:`.crb` (the accuracy limit), :mod:`.runner` (parallel, resumable chunks),
:mod:`.summary` (medians), :mod:`.claims` (the paper's claims as rules),
:mod:`.plots` (figures laid out like the paper's).
"""

PAPER_METHODS = ("gs_refined", "rs", "rs_refined")
RESELECT_METHODS = ("rs_reselect", "gs_reselect")
"""Ours, beyond the paper: refinement with inliers re-selected under the full model (:mod:`rspose.reselect`)."""
METHODS = PAPER_METHODS + RESELECT_METHODS
BOUND = "crb"
METHOD_LABELS = {"gs_refined": "GS + refinement", "rs": "RS", "rs_refined": "RS + refinement",
                 "rs_reselect": "RS + full refinement (ours)", "gs_reselect": "GS + full refinement (ours)",
                 BOUND: "accuracy limit (CRB)"}
