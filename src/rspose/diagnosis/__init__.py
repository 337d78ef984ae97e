"""Sim-to-real gap diagnosis: where the gap lies, which unmodelled effect causes it, how far it shrinks.

See :mod:`rspose.diagnosis.diagnose` for the method; :mod:`.twin` for the
twin, :mod:`.effects` for the forward models, :mod:`.registry` for the effects and their fitters (:mod:`.fitters`), :mod:`.decision` for the verdict.
"""
