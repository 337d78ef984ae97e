"""Errors raised by the dataset loader.

Every problem is reported as one line ``file:row:field: message``:

* ``file`` is the file name inside the dataset folder (``dataset.yaml``,
  ``frames.csv``, ``ins.csv`` or an image path),
* ``row`` is the 1-based line number in that file (0 when the problem concerns
  the file as a whole, e.g. it is missing),
* ``field`` is the column or the dotted YAML key (``-`` when none applies).
"""

from __future__ import annotations


def issue(file: str, row: int, field: str, message: str) -> str:
    """Format one problem as ``file:row:field: message`` (newlines squashed)."""
    text = " ".join(str(message).split())
    return f"{file}:{int(row)}:{field or '-'}: {text}"


class DatasetError(ValueError):
    """A dataset folder violates ``rspose-dataset/1``.

    ``errors`` lists every problem found, each a one-line ``file:row:field:
    message``; ``str(exc)`` joins them with newlines (one problem, one line).
    """

    def __init__(self, errors: list[str] | str):
        self.errors = [errors] if isinstance(errors, str) else list(errors)
        super().__init__("\n".join(self.errors))
