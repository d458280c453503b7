"""Command-line parsing from config types (tyro), shared by every ``fourcnet`` subcommand.

A subcommand's arguments are a frozen dataclass with a docstring under each field, the same
convention as every component config: `parse` turns it into typed flags (choices from
``Literal`` fields, ``--record/--no-record`` for booleans, nested configs as
``--terrain.size``), one default shown per flag. Bad flags exit with code 2 and a message
that names the flag; there is never a traceback.

Earlier releases spelled nested flags with dashes and comma lists (``--terrain-size 30,30``,
``--sim-comms-csp 0.5``); `parse` still accepts those spellings and rewrites them to the
dotted form, so scripts and study notes written for them keep working.
"""

from __future__ import annotations

import dataclasses
import sys
import types
import typing
from collections.abc import Sequence
from typing import Any, TypeVar

T = TypeVar("T")


def _nested_fields(cls: type, prefix: str = "") -> dict[str, Any]:
    """Return ``{dotted path: field type}`` of every leaf field of dataclass ``cls``."""
    out: dict[str, Any] = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        path = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(tp):
            out.update(_nested_fields(tp, f"{path}."))
        else:
            out[path] = tp
    return out


def _is_tuple(tp: Any) -> bool:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return any(_is_tuple(a) for a in typing.get_args(tp) if a is not type(None))
    return origin is tuple


def legacy_flags(cls: type) -> dict[str, tuple[str, bool]]:
    """Return ``{old dashed flag: (tyro flag, is a tuple field)}`` for the nested fields."""
    out: dict[str, tuple[str, bool]] = {}
    for path, tp in _nested_fields(cls).items():
        new = "--" + path.replace("_", "-")
        old = "--" + path.replace("_", "-").replace(".", "-")
        out[old] = (new, _is_tuple(tp))
        out[new] = (new, _is_tuple(tp))
    return out


def normalise_argv(argv: Sequence[str], cls: type) -> list[str]:
    """Rewrite dashed nested flags (``--terrain-size 30,30``) to tyro's (``--terrain.size 30
    30``); ``--flag=value`` forms are split; everything else passes through unchanged."""
    table = legacy_flags(cls)
    out: list[str] = []
    i = 0
    args = list(argv)
    while i < len(args):
        tok = args[i]
        i += 1
        if not tok.startswith("--"):
            out.append(tok)
            continue
        key, eq, val = tok.partition("=")
        key_us = key.replace("_", "-")
        if key_us not in table:
            out.append(tok)
            continue
        new, is_tuple = table[key_us]
        out.append(new)
        values = [val] if eq else []
        if not eq and is_tuple and i < len(args) and "," in args[i]:
            values = [args[i]]
            i += 1
        for v in values:
            out.extend([p for p in v.replace(",", " ").split() if p] if is_tuple else [v])
    return out


def parse(
    cls: type[T],
    argv: Sequence[str] | None,
    prog: str,
    description: str | None = None,
    default: T | None = None,
) -> T:
    """Return an instance of dataclass ``cls`` from the flags ``argv`` (tyro).

    ``default`` (an instance) supplies the shown defaults, so a TOML file loaded through
    `testbed.core.config.from_dict` and then overridden by flags shows the file's values.
    ``--help`` prints the typed help and exits 0; a bad flag exits 2 naming it.
    """
    import tyro

    args = normalise_argv(sys.argv[1:] if argv is None else argv, cls)
    return tyro.cli(
        cls,
        args=args,
        prog=prog,
        description=description,
        default=default,
    )
