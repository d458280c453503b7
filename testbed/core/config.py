"""Config plumbing: frozen dataclasses with field docstrings, built from dicts, TOML or flags.

Every component's config is a frozen dataclass whose fields carry a string literal right
under them (the field's docstring, with units). This module reads those docstrings (for
``--help``), builds a config from a mapping with errors that name the unknown or invalid
field, and turns configs into argparse flags and back.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import math
import numbers
import textwrap
import tomllib
import types
import typing
from collections.abc import Mapping
from functools import cache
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


@cache
def field_docs(cls: type) -> dict[str, str]:
    """Return ``{field name: docstring}`` read from the string literals under each field."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            src = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        body = ast.parse(src).body[0].body  # type: ignore[attr-defined]
        for prev, node in zip(body, body[1:], strict=False):
            if (
                isinstance(prev, ast.AnnAssign)
                and isinstance(prev.target, ast.Name)
                and isinstance(node, ast.Expr)
                and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)
            ):
                docs[prev.target.id] = " ".join(node.value.value.split())
    return docs


def _resolved_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _coerce(cls: type, name: str, tp: Any, value: Any) -> Any:
    """Return ``value`` converted to the field type ``tp``; raise ConfigError naming the field."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    where = f"{cls.__name__}.{name}"
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        non_none = [a for a in args if a is not type(None)]
        return _coerce(cls, name, non_none[0], value)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a table of {tp.__name__} fields, got {value!r}")
        return from_dict(tp, value, prefix=f"{where}.")
    if origin is tuple:
        if isinstance(value, str):
            value = [v for v in value.replace(",", " ").split() if v]
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(cls, name, args[0], v) for v in value)
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}: {value!r}")
        return tuple(_coerce(cls, name, a, v) for a, v in zip(args, value, strict=True))
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("1", "true", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"{where}: expected true/false, got {value!r}")
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int | str | float):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        try:
            f = float(value)
        except ValueError:
            raise ConfigError(f"{where}: expected an integer, got {value!r}") from None
        if not math.isfinite(f) or f != int(f):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return int(f)
    if tp is float:
        if isinstance(value, bool):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: expected a number, got {value!r}") from None
        if not math.isfinite(f):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return f
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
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
    hints = _resolved_types(cls)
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
) -> None:
    """Raise ConfigError naming ``cls_name.name`` when ``value`` lies outside ``[lo, hi]``.

    NaN, infinities and non-numbers are always outside (``nan <= lo`` is False, so a plain
    comparison would let NaN through).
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


def _flag_name(path: str) -> str:
    return "--" + path.replace("_", "-").replace(".", "-")


def add_flags(parser: argparse.ArgumentParser, cls: type, prefix: str = "") -> None:
    """Add one ``--flag`` per (nested) field of ``cls``; defaults are None (= keep config)."""
    hints = _resolved_types(cls)
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        path = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(tp):
            add_flags(parser, tp, prefix=f"{path}.")
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        help_ = f"{docs.get(f.name, '')} (default: {default})".replace("%", "%%")
        parser.add_argument(_flag_name(path), dest=path, default=None, metavar="V", help=help_)


def collect_flags(ns: argparse.Namespace, cls: type, prefix: str = "") -> dict[str, Any]:
    """Return the nested override dict of every flag of ``cls`` given on the command line."""
    hints = _resolved_types(cls)
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        path = f"{prefix}{f.name}"
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            sub = collect_flags(ns, tp, prefix=f"{path}.")
            if sub:
                out[f.name] = sub
        else:
            v = getattr(ns, path, None)
            if v is not None:
                out[f.name] = v
    return out


def merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``base`` updated recursively by ``override`` (tables merge, values replace)."""
    out = dict(base)
    for k, v in override.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out
