"""The ``platform`` declaration of ``dataset.yaml`` (format ``rspose-dataset/1.1``).

A dataset may declare the vehicle that carries the GPS/INS and the camera. Two spellings::

    platform: car
    platform: {type: car, forward_in_ins: [x, y, z], up_in_ins: [x, y, z]}

``forward_in_ins`` is the car's forward axis in the INS body frame, default
:data:`DEFAULT_FORWARD_IN_INS` (ISO 8855 body axes: x forward, y left, z up); any
three finite numbers with a nonzero norm, normalised on load. ``up_in_ins`` is the
car's up axis (the normal of the road under its wheels) in the same frame: when given,
three finite numbers of nonzero norm within :data:`UP_ORTHOGONAL_TOL` (cosine) of a right
angle to ``forward_in_ins``, normalised on load (``Platform.up_in_ins`` keeps what was
declared). The axis the localiser uses, ``Platform.up_axis``, is the declared one or, when
none is declared, :data:`DEFAULT_UP_IN_INS` if it is within :data:`DEFAULT_UP_TOL` of a
right angle to the forward axis; either is made exactly orthogonal to it (its component
along the forward axis removed). Otherwise ``up_axis`` is None: nothing assumes an up
axis. Absent platform: no vehicle-motion prior.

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
PLATFORM_FIELDS = ("type", "forward_in_ins", "up_in_ins")
DEFAULT_FORWARD_IN_INS = (1.0, 0.0, 0.0)
DEFAULT_UP_IN_INS = (0.0, 0.0, 1.0)
UP_ORTHOGONAL_TOL = 0.01     # |cos| allowed between a declared up axis and the forward axis (0.6 deg)
DEFAULT_UP_TOL = 0.1         # |cos| up to which the default up axis is used (5.7 deg: a pitched INS)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, (bool, np.bool_)) \
        and math.isfinite(float(x))


def _unit(v: Any) -> np.ndarray:
    """``v`` as a read-only unit (3,) array; ``ValueError`` ("must ...") unless 3 finite numbers of
    finite nonzero norm."""
    items = list(v) if isinstance(v, (list, tuple, np.ndarray)) else None
    if items is None or len(items) != 3 or not all(_is_number(x) for x in items):
        raise ValueError(f"must be a list of 3 finite numbers, got {_show(v)}")
    a = np.array([float(x) for x in items])
    n = float(np.linalg.norm(a))
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f"must have a finite nonzero norm, got {_show(v)}")
    a = a / n
    a.setflags(write=False)
    return a


def _declared_up(up: Any, forward: np.ndarray) -> np.ndarray:
    """A declared up axis checked: unit, within :data:`UP_ORTHOGONAL_TOL` of a right angle to
    ``forward`` (``ValueError`` "must ..." otherwise)."""
    a = _unit(up)
    if abs(float(a @ forward)) > UP_ORTHOGONAL_TOL:
        raise ValueError(f"must be at right angles to forward_in_ins (cosine {float(a @ forward):.3g}), "
                         f"got {_show(up)}")
    return a


def _orthogonal_to(a: np.ndarray, forward: np.ndarray) -> np.ndarray:
    u = a - (a @ forward) * forward
    u = u / np.linalg.norm(u)
    u.setflags(write=False)
    return u


@dataclass(frozen=True, eq=False)
class Platform:
    """A declared vehicle: ``type`` (one of :data:`PLATFORM_TYPES`), its forward axis in the INS
    body frame, ``forward_in_ins`` (unit (3,), read-only; normalised here), and its up axis
    ``up_in_ins`` (unit (3,), or None when undeclared; module docstring). Raises ``ValueError``
    (one line) on an unknown type, an axis that is not 3 finite numbers of nonzero norm, or an up
    axis too far from a right angle to the forward one (its message starts with ``up_in_ins:``)."""

    type: str
    forward_in_ins: np.ndarray = DEFAULT_FORWARD_IN_INS  # type: ignore[assignment]
    up_in_ins: np.ndarray | None = None          # as declared (unit), None when not declared

    def __post_init__(self) -> None:
        if self.type not in PLATFORM_TYPES:
            raise ValueError(f"unknown platform type {self.type!r}; expected one of {', '.join(PLATFORM_TYPES)}")
        f = _unit(self.forward_in_ins)
        object.__setattr__(self, "forward_in_ins", f)
        if self.up_in_ins is not None:
            try:
                object.__setattr__(self, "up_in_ins", _declared_up(self.up_in_ins, f))
            except ValueError as e:
                raise ValueError(f"up_in_ins: {e}") from None

    @property
    def up_axis(self) -> np.ndarray | None:
        """The up axis the localiser uses (module docstring): unit, orthogonal to the forward axis,
        or None when none is declared and the default is not near a right angle to it."""
        f = self.forward_in_ins
        if self.up_in_ins is not None:
            return _orthogonal_to(self.up_in_ins, f)
        a = np.array(DEFAULT_UP_IN_INS)
        return _orthogonal_to(a, f) if abs(float(a @ f)) <= DEFAULT_UP_TOL else None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Platform):
            return NotImplemented
        ua, ub = self.up_in_ins, other.up_in_ins
        same_up = (ua is None and ub is None) or (ua is not None and ub is not None and bool(np.array_equal(ua, ub)))
        return self.type == other.type and bool(np.array_equal(self.forward_in_ins, other.forward_in_ins)) \
            and same_up

    def __hash__(self) -> int:
        up = None if self.up_in_ins is None else tuple(self.up_in_ins.tolist())
        return hash((self.type, tuple(self.forward_in_ins.tolist()), up))

    def to_yaml(self) -> dict[str, Any]:
        """The ``platform`` value written to ``dataset.yaml`` (the mapping spelling, 12 significant
        digits; ``up_in_ins`` only when it was declared)."""
        out: dict[str, Any] = {"type": self.type, "forward_in_ins": [float(f"{x:.12g}") for x in self.forward_in_ins]}
        if self.up_in_ins is not None:
            out["up_in_ins"] = [float(f"{x:.12g}") for x in self.up_in_ins]
        return out

    def describe(self) -> str:
        """One line for a summary: the type, the forward axis and the up axis used, in the INS frame."""
        f = ", ".join(f"{x:.4f}" for x in self.forward_in_ins)
        up = self.up_axis
        u = "undeclared" if up is None else "[" + ", ".join(f"{x:.4f}" for x in up) + "]"
        return f"{self.type}, forward_in_ins [{f}], up_in_ins {u}"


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
    forward = None
    try:
        forward = _unit(value.get("forward_in_ins", DEFAULT_FORWARD_IN_INS))
    except ValueError as e:
        problems.append((f"{K}.forward_in_ins", str(e)))
    if "up_in_ins" in value:
        try:
            if forward is None:
                _unit(value["up_in_ins"])
            else:
                _declared_up(value["up_in_ins"], forward)
        except ValueError as e:
            problems.append((f"{K}.up_in_ins", str(e)))
    if problems:
        return None, problems
    return Platform(value["type"], value.get("forward_in_ins", DEFAULT_FORWARD_IN_INS), value.get("up_in_ins")), []
