"""Stage machinery of the pipeline: configuration, caches, executors, per-process state.

* :mod:`.config`    loading and checking the pipeline configuration
* :mod:`.cache`     stage manifests, atomic outputs, cache keys
* :mod:`.runtime`   running one cached stage (timing, peak memory)
* :mod:`.executor`  per-frame work on a local process pool or a Dask cluster
* :mod:`.context`   the dataset of a folder, loaded once per process
* :mod:`.artifacts` file names, columns, readers, writers and schema versions of every stage output (TUM too)
* :mod:`.entry`     what every command-line entry point checks first, and how it ends
* :mod:`.logs`      the command-line tools' messages through :mod:`logging` (``-v`` / ``-q``)

The stages themselves are the modules of the top-level ``pipeline/`` package.
"""
