"""Structure-from-motion parts of the Streetview pipeline: features, matching, the map.

* :mod:`.sift`          pycolmap SIFT wrapper
* :mod:`.matching`      descriptor matching (ratio test, mutual check)
* :mod:`.pairs`         map image pairs from the GPS/INS poses
* :mod:`.verification`  geometric verification of two-view matches
* :mod:`.tracks`        union-find tracks over pairwise matches
* :mod:`.triangulation` rolling-shutter aware multi-view triangulation
* :mod:`.retrieval`     visual words and VLAD vectors for map-frame retrieval
* :mod:`.colmap_export` export of the map as a COLMAP model

Conventions: transforms ``target_from_source`` (``cam_from_world``), points
``point3D_in_world``.
"""
