"""Typed configuration: dataclasses hold every default, YAML files and ``SET=`` overrides only override.

Contract
--------
A configuration section is a dataclass whose fields carry a type annotation and a default; nested
sections are dataclass-typed fields. That dataclass is the one place a default lives.

* :func:`build` turns a nested mapping (parsed YAML) into an instance. Every key must name a field
  (an unknown key is a :class:`ConfigError` naming the dotted key and the source), every value must
  have the field's type (``int`` is accepted for ``float``; ``None`` only where the annotation
  allows it; ``Literal[...]`` lists the allowed values), and missing keys take the defaults (a
  missing key of a field without a default is an error). A nested mapping overrides the values of
  the field's declared default instance key by key.
* :func:`load` reads a YAML file (a missing or unparsable file is a one-line :class:`ConfigError`),
  applies ``section.key=value`` overrides (the value parsed as YAML, checked against the same
  schema, the error naming the override) and builds the instance.
* :func:`to_dict` is the plain, JSON-able form of an instance (what cache keys hash).
* :func:`dump_yaml` writes the full effective configuration (every default made visible).

Supported annotations: ``bool``, ``int``, ``float``, ``str``, ``Literal[...]``, unions with
``None`` or of scalar types (``int | str``), ``list[T]``, ``tuple[T, ...]``, ``dict[str, T]`` and
nested dataclasses.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, Union

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file, key, value or override is invalid (the message is one line)."""


def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        return " | ".join(_name(a) for a in typing.get_args(tp))
    if origin is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if tp is type(None):
        return "null"
    if isinstance(tp, type):
        return tp.__name__
    return str(tp).replace("typing.", "")


def _coerce(tp: Any, value: Any, where: str) -> Any:
    """``value`` checked against the annotation ``tp`` (and converted where lossless: int -> float)."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, where)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None:
            if type(None) in args:
                return None
            raise ConfigError(f"{where}: null is not allowed (expected {_name(tp)})")
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(a, value, where)
            except ConfigError as e:
                errors.append(e)
        raise ConfigError(f"{where}: expected {_name(tp)}, got {value!r}")
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{where}: expected one of {list(allowed)}, got {value!r}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        item = args[0] if args else Any
        out = [_coerce(item, v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        args = typing.get_args(tp)
        vt = args[1] if len(args) == 2 else Any
        return {str(k): _coerce(vt, v, f"{where}.{k}") for k, v in value.items()}
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str) and value.strip().lower() in (".inf", "inf", "+inf"):
            return math.inf
    elif tp is str:
        if isinstance(value, str):
            return value
    elif isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ConfigError(f"{where}: expected {_name(tp)}, got {value!r}")


def _build(cls: type[T], data: Any, where: str) -> T:
    if isinstance(data, cls):
        return data
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {data!r}")
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = [k for k in data if k not in names]
    if unknown:
        key = f"{where}.{unknown[0]}" if where else str(unknown[0])
        raise ConfigError(f"unknown key {key!r} (known keys here: {', '.join(names)})")
    missing = [f.name for f in dataclasses.fields(cls) if f.init and f.name not in data
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        key = f"{where}.{missing[0]}" if where else missing[0]
        raise ConfigError(f"missing key {key!r} (it has no default)")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kw = {}
    for k, v in data.items():
        base = _field_default(fields[k])
        if isinstance(v, dict) and dataclasses.is_dataclass(base):
            v = _merge(to_dict(base), v)  # a partial nested section overrides the declared default's values
        kw[k] = _coerce(hints[k], v, f"{where}.{k}" if where else k)
    return cls(**kw)


def _field_default(f: dataclasses.Field) -> Any:
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None if f.default is dataclasses.MISSING else f.default


def build(cls: type[T], data: dict | None, source: str = "<config>") -> T:
    """An instance of the dataclass ``cls`` from a nested mapping; errors name ``source``."""
    try:
        return _build(cls, data, "")
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None


def read_yaml(path: str | Path) -> dict:
    """The mapping in a YAML file; a missing, unreadable or non-mapping file is a one-line error."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such configuration file") from None
    except OSError as e:
        raise ConfigError(f"{p}: cannot read: {e.strerror or e}") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        raise ConfigError(f"{p}: not valid YAML{at}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the top level must be a mapping")
    return data


def set_value(data: dict, assignment: str) -> None:
    """Apply ``a.b.c=value`` (value parsed as YAML) to the nested mapping ``data`` in place."""
    if "=" not in assignment:
        raise ConfigError(f"override {assignment!r}: expected section.key=value")
    dotted, raw = assignment.split("=", 1)
    keys = [k for k in dotted.strip().split(".")]
    if not all(keys):
        raise ConfigError(f"override {assignment!r}: empty key")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        raise ConfigError(f"override {assignment!r}: the value is not valid YAML") from None
    node = data
    for k in keys[:-1]:
        nxt = node.get(k)
        if nxt is None:
            nxt = node[k] = {}
        if not isinstance(nxt, dict):
            raise ConfigError(f"override {assignment!r}: {k!r} is not a section")
        node = nxt
    node[keys[-1]] = value


def load(cls: type[T], path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> T:
    """``cls`` with the file at ``path`` (None: no file, the defaults) and ``overrides`` applied."""
    data = read_yaml(path) if path is not None else {}
    cfg = build(cls, data, str(path) if path is not None else "<defaults>")
    for ov in overrides:
        one: dict = {}
        set_value(one, ov)
        build(cls, _merge(to_dict(cfg), one), f"{path if path is not None else '<defaults>'}: override {ov!r}")
        set_value(data, ov)
    return build(cls, data, str(path) if path is not None else "<defaults>")


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def to_dict(cfg: Any) -> Any:
    """Plain nested dicts / lists of a configuration instance."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, (list, tuple)):
        return [to_dict(v) for v in cfg]
    if isinstance(cfg, dict):
        return {k: to_dict(v) for k, v in cfg.items()}
    return cfg


def replace(cfg: T, **changes: Any) -> T:
    """A copy of ``cfg`` with dotted-path changes (``replace(c, **{"map.matching.ratio": 0.7})``), checked."""
    data = to_dict(cfg)
    for dotted, value in changes.items():
        node = data
        keys = dotted.split(".")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return build(type(cfg), data, "replace()")


def dump_yaml(cfg: Any) -> str:
    """The full effective configuration as YAML (defaults included)."""
    return yaml.safe_dump(to_dict(cfg), sort_keys=False, default_flow_style=None)
