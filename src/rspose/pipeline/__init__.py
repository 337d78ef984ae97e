"""Library code of the Streetview pipeline (``pipeline/`` holds the stage scripts).

Modules, one job each:

* :mod:`.cache`         stage manifests, atomic outputs, cache keys
* :mod:`.executor`      per-frame work on a local process pool or a Dask cluster
* :mod:`.runtime`       stage timing, peak memory, logging
* :mod:`.config`        loading and validating ``configs/pipeline.yaml``
* :mod:`.sift`          pycolmap SIFT wrapper
* :mod:`.matching`      descriptor matching (ratio test, mutual check)
* :mod:`.pairs`         map image pairs from the GPS/INS poses
* :mod:`.verification`  geometric verification of two-view matches
* :mod:`.tracks`        union-find tracks over pairwise matches
* :mod:`.triangulation` rolling-shutter aware multi-view triangulation
* :mod:`.colmap_export` export of the map as a COLMAP model
* :mod:`.tum`           TUM trajectory writer

Conventions: transforms ``target_from_source`` (``cam_from_world``), points
``point3D_in_world``, quaternions scalar-first ``(qw, qx, qy, qz)`` unless a
file format says otherwise (TUM and pycolmap's ``Rotation3d`` are scalar-last,
and the code converting to them says so).
"""
