"""Messages of the pipeline's command-line tools, through :mod:`logging`.

Contract
--------
Two logger trees: ``rspose`` (the library; the stage machinery logs as ``rspose.stages``) and
``pipeline`` (the stage scripts). Library code only emits; a command-line entry point calls
:func:`configure` once with a verbosity:

* ``QUIET`` (``-q``): warnings and errors only, and no progress bars (the caller passes
  :func:`progress_off` to the executor); a successful run prints nothing.
* ``NORMAL`` (default): the stage lines (``[stage] running ...``, ``[stage] done ...``) on stderr,
  unprefixed, as INFO; progress bars on.
* ``VERBOSE`` (``-v``): also DEBUG detail (cache keys, inputs, files written with their schema ids,
  the executor, the dataset check), prefixed ``debug <logger>:``.

Without :func:`configure` (the library used from Python) the standard :mod:`logging` defaults
apply: warnings only, unless the application sets up logging itself.
"""

from __future__ import annotations

import logging
import sys

LOGGERS = ("rspose", "pipeline")
QUIET, NORMAL, VERBOSE = -1, 0, 1
_LEVELS = {QUIET: logging.WARNING, NORMAL: logging.INFO, VERBOSE: logging.DEBUG}


class _Formatter(logging.Formatter):
    """INFO as the bare message (the pipeline's lines as they always were); others with their level."""

    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.levelno == logging.INFO:
            return msg
        if record.levelno == logging.DEBUG:
            return f"debug {record.name}: {msg}"
        return f"{record.levelname.lower()}: {msg}"


def verbosity(verbose: bool, quiet: bool) -> int:
    """The verbosity of the ``-v`` / ``-q`` flags (``-q`` wins if both are given)."""
    return QUIET if quiet else VERBOSE if verbose else NORMAL


def configure(level: int = NORMAL) -> None:
    """One stderr handler on each of :data:`LOGGERS` at the level of ``level`` (idempotent)."""
    if level not in _LEVELS:
        raise ValueError(f"verbosity must be one of {sorted(_LEVELS)}, got {level!r}")
    for name in LOGGERS:
        logger = logging.getLogger(name)
        for h in [h for h in logger.handlers if getattr(h, "_rspose_cli", False)]:
            logger.removeHandler(h)
        handler = logging.StreamHandler(sys.stderr)
        handler._rspose_cli = True  # type: ignore[attr-defined]
        handler.setFormatter(_Formatter())
        logger.addHandler(handler)
        logger.setLevel(_LEVELS[level])
        logger.propagate = False


def progress_off(level: int) -> bool:
    """Whether progress bars are off at this verbosity."""
    return level <= QUIET
