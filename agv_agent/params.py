"""Map TOML/msgpack tables onto frozen parameter dataclasses, and back.

A dataclass's field names *are* the user's config keys, so the planner, tracker, camera and
mapping modules declare their tunables once and the scenario loader accepts them with no extra
code. Errors name the key path (`planner.weight_heading`), the caller adds the file name.
"""
from __future__ import annotations

import dataclasses
import math
import typing


class ParamError(ValueError):
    def __init__(self, path: str, message: str):
        super().__init__(f"{path}: {message}")
        self.path = path
        self.message = message


def _coerce(tp, value, path: str):
    origin = typing.get_origin(tp)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamError(path, f"expected a number, got {type(value).__name__} {value!r}")
        if not math.isfinite(value):
            raise ParamError(path, "must be finite")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamError(path, f"expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ParamError(path, f"expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ParamError(path, f"expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ParamError(path, f"expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ParamError(path, f"expected {len(args)} items, got {len(value)}")
        return tuple(_coerce(a, v, f"{path}[{i}]")
                     for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if origin is dict:
        key_tp, value_tp = typing.get_args(tp)
        if not isinstance(value, dict):
            raise ParamError(path, f"expected a table, got {value!r}")
        return {_coerce(key_tp, k, path): _coerce(value_tp, v, f"{path}.{k}")
                for k, v in value.items()}
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        errors = []
        for arg in typing.get_args(tp):
            if arg is type(None):
                if value is None:
                    return None
                continue
            try:
                return _coerce(arg, value, path)
            except ParamError as exc:
                errors.append(exc.message)
        raise ParamError(path, "; ".join(errors) or "bad value")
    if typing.get_origin(tp) is typing.Literal:
        if value not in typing.get_args(tp):
            raise ParamError(path, f"{value!r} is not one of {typing.get_args(tp)}")
        return value
    return value


def from_table(cls, table: dict | None, path: str, base=None):
    """Build `cls` from `table`, starting from `base` (an instance) or the defaults.

    Unknown keys and wrongly typed values raise ParamError naming `path.key`.
    """
    table = table or {}
    if not isinstance(table, dict):
        raise ParamError(path, f"expected a table, got {table!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    values = {}
    for key, value in table.items():
        if key not in names:
            known = ", ".join(sorted(names))
            raise ParamError(f"{path}.{key}" if path else key, f"unknown key (known: {known})")
        values[key] = _coerce(hints[key], value, f"{path}.{key}" if path else key)
    try:  # a dataclass may check its values in __post_init__ (MpcParams, CameraParams, ...)
        obj = dataclasses.replace(base, **values) if base is not None else cls(**values)
    except ValueError as exc:
        raise ParamError(path, str(exc)) from None
    check = getattr(obj, "validate", None)
    if callable(check):
        try:
            check()
        except ValueError as exc:
            raise ParamError(path, str(exc)) from None
    return obj


def to_table(obj) -> dict:
    """Dataclass -> plain dict of msgpack/TOML-friendly values (tuples become lists)."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        out[f.name] = list(v) if isinstance(v, tuple) else dict(v) if isinstance(v, dict) else v
    return out
