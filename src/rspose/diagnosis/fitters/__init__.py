"""The fitters of the effects, one module per family: :mod:`.geometric` (and discrete),
:mod:`.recorded_motion` (per-frame motion read off the GPS/INS), :mod:`.noise` (image and GPS/INS
noise) and :mod:`.motion_blur`; :mod:`.base` holds the :class:`~.base.Fit` they return and the
:class:`~.base.FitContext` they take. The registry (:mod:`rspose.diagnosis.registry`) names each
effect's fitter."""
