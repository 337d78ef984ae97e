"""The Streetview pipeline (paper Section IV-B) as staged, cached scripts.

Stages, in order; each is ``python -m pipeline.<stage> --help`` and has
``main(cfg, dataset, *input_dirs, out_dir, overwrite=False, executor=None) -> Path``:

1. :mod:`pipeline.features`  SIFT for every frame
2. :mod:`pipeline.map`       map from the even frames, triangulated with the GPS/INS pose of each scanline
3. :mod:`pipeline.match`     2D-3D matches of every odd (query) frame
4. :mod:`pipeline.localize`  pose and velocity per query and method
5. :mod:`pipeline.evaluate`  errors per scanline against GPS/INS (paper Eq. 10, 11), speed error
6. :mod:`pipeline.report`    ``reports/<name>/``: frames.csv, table_I.csv, report.pdf, trajectories

A stage imports no other stage: every file it reads or writes is in :mod:`rspose.stages.artifacts`
and its configuration in :mod:`rspose.stages.config`. Only :mod:`pipeline.run` imports the stages
and runs them in order; :mod:`pipeline.table` combines Table I of several datasets. Outputs go to
``build/<dataset name>/<stage>/``.
"""

from rspose.stages.artifacts import STAGES

__all__ = ["STAGES"]
