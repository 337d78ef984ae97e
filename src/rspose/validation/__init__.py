"""Validation of the sim-to-real diagnosis on data whose effect it is not told.

:mod:`.protocol` plans the trials (drives, effects, magnitudes), :mod:`.trials` runs one trial and
saves its report, :mod:`.scoring` scores a report against its truth, :mod:`.reporting` writes a
round's tables and figures, :mod:`.rescoring` re-decides, re-diagnoses or adds the where oracle to
saved trials, and :mod:`.runner` runs a round. ``scripts/validate_diagnosis.py`` is their CLI.
"""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[3]
