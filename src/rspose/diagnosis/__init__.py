"""Sim-to-real gap diagnosis: where the gap lies, which unmodelled effect causes it, how far it shrinks.

See :mod:`rspose.diagnosis.diagnose` for the method; :mod:`.twin` for the
twin, :mod:`.effects` for the forward models, :mod:`.fit` for the fits.
"""
