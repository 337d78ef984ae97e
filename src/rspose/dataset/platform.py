"""The ``platform`` declaration of ``dataset.yaml`` (format ``rspose-dataset/1.1``).

A dataset may declare the vehicle that carries the GPS/INS and the camera. Two spellings::

    platform: car
    platform: {type: car, forward_in_ins: [x, y, z]}

``forward_in_ins`` is the car's forward axis in the INS body frame, default
:data:`DEFAULT_FORWARD_IN_INS` (ISO 8855 body axes: x forward, y left, z up); any
three finite numbers with a nonzero norm, normalised on load. Absent: no platform,
so no vehicle-motion prior.

Contract of the prior it declares: a car without side slip moves its INS origin
along the forward axis, ``dp/dt = R_world_from_ins (speed * forward_in_ins)``.

:func:`parse_platform` validates the YAML value and returns ``(Platform | None,
[(dotted key, message), ...])``; :meth:`Platform.to_yaml` is its inverse (the
mapping spelling, always).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

PLATFORM_KEY = "platform"
PLATFORM_TYPES = ("car",)
PLATFORM_FIELDS = ("type", "forward_in_ins")
DEFAULT_FORWARD_IN_INS = (1.0, 0.0, 0.0)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, (bool, np.bool_)) \
        and math.isfinite(float(x))


@dataclass(frozen=True, eq=False)
class Platform:
    """A declared vehicle: ``type`` (one of :data:`PLATFORM_TYPES`) and its forward axis in the INS
    body frame, ``forward_in_ins`` (unit (3,), read-only; normalised here). Raises ``ValueError``
    (one line) on an unknown type or an axis that is not 3 finite numbers of nonzero norm."""

    type: str
    forward_in_ins: np.ndarray = DEFAULT_FORWARD_IN_INS  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.type not in PLATFORM_TYPES:
            raise ValueError(f"unknown platform type {self.type!r}; expected one of {', '.join(PLATFORM_TYPES)}")
        v = self.forward_in_ins
        items = list(v) if isinstance(v, (list, tuple, np.ndarray)) else None
        if items is None or len(items) != 3 or not all(_is_number(x) for x in items):
            raise ValueError(f"must be a list of 3 finite numbers, got {_show(v)}")
        a = np.array([float(x) for x in items])
        n = float(np.linalg.norm(a))
        if not (n > 0.0 and math.isfinite(n)):
            raise ValueError(f"must have a finite nonzero norm, got {_show(v)}")
        a = a / n
        a.setflags(write=False)
        object.__setattr__(self, "forward_in_ins", a)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Platform):
            return NotImplemented
        return self.type == other.type and bool(np.array_equal(self.forward_in_ins, other.forward_in_ins))

    def __hash__(self) -> int:
        return hash((self.type, tuple(self.forward_in_ins.tolist())))

    def to_yaml(self) -> dict[str, Any]:
        """The ``platform`` value written to ``dataset.yaml`` (the mapping spelling, 12 significant digits)."""
        return {"type": self.type, "forward_in_ins": [float(f"{x:.12g}") for x in self.forward_in_ins]}

    def describe(self) -> str:
        """One line for a summary: the type and the forward axis in the INS frame."""
        f = ", ".join(f"{x:.4f}" for x in self.forward_in_ins)
        return f"{self.type}, forward_in_ins [{f}]"


def _show(v: Any) -> str:
    text = repr(v.tolist() if isinstance(v, np.ndarray) else v)
    return text if len(text) <= 60 else text[:57] + "..."


def parse_platform(value: Any) -> tuple[Platform | None, list[tuple[str, str]]]:
    """The ``platform`` value of ``dataset.yaml`` as a :class:`Platform`, or None and the problems
    as ``(dotted key, message)`` pairs (``platform``, ``platform.type``, ``platform.forward_in_ins``,
    ``platform.<unknown key>``)."""
    K = PLATFORM_KEY
    if isinstance(value, str):
        try:
            return Platform(value), []
        except ValueError as e:
            return None, [(K, str(e))]
    if not isinstance(value, dict):
        return None, [(K, f"must be a platform type ({', '.join(PLATFORM_TYPES)}) or a mapping with "
                          f"{', '.join(PLATFORM_FIELDS)}, got {_show(value)}")]
    problems = [(f"{K}.{k}", f"unknown key (allowed: {', '.join(sorted(PLATFORM_FIELDS))})")
                for k in sorted(map(str, set(value) - set(PLATFORM_FIELDS)))]
    if "type" not in value:
        problems.append((f"{K}.type", "required key missing"))
    elif value["type"] not in PLATFORM_TYPES:
        problems.append((f"{K}.type", f"unknown platform type {_show(value['type'])}; expected one of "
                                      f"{', '.join(PLATFORM_TYPES)}"))
    if "forward_in_ins" in value:
        try:
            Platform(PLATFORM_TYPES[0], value["forward_in_ins"])
        except ValueError as e:
            problems.append((f"{K}.forward_in_ins", str(e)))
    if problems:
        return None, problems
    return Platform(value["type"], value.get("forward_in_ins", DEFAULT_FORWARD_IN_INS)), []
