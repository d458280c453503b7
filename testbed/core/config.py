"""Config plumbing: frozen dataclasses with field docstrings, built from dicts and TOML.

Every component's config is a frozen dataclass whose fields carry a string literal right
under them (the field's docstring, with units; `testbed.core.cli` turns them into ``--help``).
This module builds a config from a mapping (a TOML file, a run folder's JSON) with errors
that name the unknown key or the field of a wrong-typed or invalid value, and holds the
error types every command maps to exit codes.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class UserError(Exception):
    """A mistake the user can fix (bad input, a missing or corrupt file, an occupied or
    unwritable output folder); the message is one line naming the problem and the fix.

    The ``fourcnet`` command prints it and exits with code 2, never with a traceback. Every
    such error class (ConfigError, WeightsError, DatasetError, RunFolderError, ...) derives
    from it.
    """


class RunFailed(Exception):
    """A run that started from a valid config could not finish (physics divergence, a NaN
    training loss); the ``fourcnet`` command prints the one-line reason and exits with 1."""


class ConfigError(UserError, ValueError):
    """A config value or key is wrong; the message names the field and the fix."""


_NAMES = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}


def _type_name(tp: Any) -> str:
    """Return how a message names values of type ``tp`` ("an integer", "one of a, b")."""
    if typing.get_origin(tp) is typing.Literal:
        return "one of " + ", ".join(str(a) for a in typing.get_args(tp))
    if typing.get_origin(tp) is tuple:
        return "a list"
    if dataclasses.is_dataclass(tp):
        return f"a table of {tp.__name__} fields"
    return _NAMES.get(tp, getattr(tp, "__name__", str(tp)))


def _coerce(cls: type, name: str, tp: Any, value: Any) -> Any:
    """Return ``value`` checked against (and converted to) the field type ``tp``.

    TOML and JSON carry types, so a value of the wrong type (a string for a number, a number
    for a choice, a float for an integer) is a ConfigError naming ``cls.name``, the type
    expected and the value given. Integers pass for floats; lists become tuples.
    """
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    where = f"{cls.__name__}.{name}"
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:
            return _coerce(cls, name, options[0], value)
        for option in options:
            try:
                return _coerce(cls, name, option, value)
            except ConfigError:
                continue
        expected = " or ".join(_type_name(a) for a in options)
        raise ConfigError(f"{where}: expected {expected}, got {value!r}")
    if origin is typing.Literal:
        if isinstance(value, bool) or value not in args or not isinstance(value, str | int):
            raise ConfigError(
                f"{where} = {value!r}; choose one of {', '.join(str(a) for a in args)}"
            )
        return value
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a table of {tp.__name__} fields, got {value!r}")
        return from_dict(tp, value, prefix=f"{where}.")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(cls, name, args[0], v) for v in value)
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}: {value!r}")
        return tuple(_coerce(cls, name, a, v) for a, v in zip(args, value, strict=True))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return int(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        try:
            f = float(value)
        except OverflowError:
            raise ConfigError(f"{where}: expected a finite number, got {value!r}") from None
        if not math.isfinite(f):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return f
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if tp is Path:
        if not isinstance(value, str | Path):
            raise ConfigError(f"{where}: expected a path, got {value!r}")
        return Path(value)
    return value


def load_toml(path: Path, what: str) -> dict[str, Any]:
    """Return the table of TOML file `path`; ConfigError ``"<what> <path>: ..."`` otherwise.

    `what` names the file's role for the message (``"--config"``, ``"study file"``): a
    missing file, undecodable text or bad TOML, and an unreadable file each name the fix.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {path}: no such file")
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{what} {path}: not valid TOML ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot read it ({exc.strerror})") from None


def load_config_file(path: Path, what: str) -> dict[str, Any]:
    """Return the table of a config file: JSON for a ``.json`` file (a run folder's
    config.json), TOML otherwise; ConfigError ``"<what> <path>: ..."`` naming the line of a
    syntax error."""
    path = Path(path)
    if path.suffix.lower() != ".json":
        return load_toml(path, what)
    if not path.is_file():
        raise ConfigError(f"{what} {path}: no such file")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{what} {path}: not valid JSON (line {exc.lineno}, column "
                          f"{exc.colno}: {exc.msg})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {path}: not valid JSON ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot read it ({exc.strerror})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{what} {path}: expected a JSON object of config fields, got "
                          f"{type(data).__name__}")
    return data


def from_dict(cls: type[T], data: Mapping[str, Any], prefix: str = "") -> T:
    """Return ``cls(**data)`` with types coerced; unknown keys raise naming the key and choices."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(
            f"unknown config key {prefix}{unknown[0]!s} for {cls.__name__}; "
            f"valid keys: {', '.join(sorted(names))}"
        )
    hints = typing.get_type_hints(cls)
    kwargs = {k: _coerce(cls, k, hints[k], v) for k, v in data.items()}
    try:
        return cls(**kwargs)  # type: ignore[return-value]
    except ConfigError:
        raise
    except (ValueError, TypeError, OverflowError) as exc:
        # A check inside __post_init__ that is not a ConfigError: name the config it came from.
        where = prefix.rstrip(".") or cls.__name__
        raise ConfigError(f"{where}: {exc}") from None


def to_dict(cfg: Any) -> dict[str, Any]:
    """Return a JSON-ready dict of a (nested) config dataclass."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            v = to_dict(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


def check_range(
    cls_name: str,
    name: str,
    value: float,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    integer: bool = False,
) -> None:
    """Raise ConfigError naming ``cls_name.name`` when ``value`` lies outside ``[lo, hi]``.

    NaN, infinities and non-numbers are always outside (``nan <= lo`` is False, so a plain
    comparison would let NaN through); with ``integer``, so is every non-integer.
    """
    lo_s = "-inf" if lo is None else f"{lo}"
    hi_s = "inf" if hi is None else f"{hi}"
    br = "(" if lo_open else "["
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(
            f"{cls_name}.{name} = {value!r} is not a number; allowed {br}{lo_s}, {hi_s}]"
        )
    if not math.isfinite(value):
        raise ConfigError(
            f"{cls_name}.{name} = {value!r} is not a finite number; allowed {br}{lo_s}, {hi_s}]"
        )
    if integer and not isinstance(value, numbers.Integral):
        raise ConfigError(
            f"{cls_name}.{name} = {value!r} is not an integer; allowed {br}{lo_s}, {hi_s}]"
        )
    bad = (lo is not None and (value <= lo if lo_open else value < lo)) or (
        hi is not None and value > hi
    )
    if bad:
        raise ConfigError(
            f"{cls_name}.{name} = {value!r} is out of range; allowed {br}{lo_s}, {hi_s}]"
        )


def check_choice(cls_name: str, name: str, value: str, choices: tuple[str, ...]) -> None:
    """Raise ConfigError naming the field when ``value`` is not one of ``choices``."""
    if value not in choices:
        raise ConfigError(f"{cls_name}.{name} = {value!r}; choose one of {', '.join(choices)}")


def merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``base`` updated recursively by ``override`` (tables merge, values replace)."""
    out = dict(base)
    for k, v in override.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out
