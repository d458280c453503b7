"""Command-line parsing from config types (tyro), shared by every ``fourcnet`` subcommand.

A subcommand's arguments are a frozen dataclass with a docstring under each field, the same
convention as every component config: `parse` turns it into typed flags (choices from
``Literal`` fields, ``--record/--no-record`` for booleans, nested configs as
``--terrain.size``), one default shown per flag. A nested config annotated
``tyro.conf.arg(name="")`` lends its fields without a prefix (``fourcnet run``'s TrialConfig:
``--seed``, ``--terrain.size``).

Errors are one line, never a traceback: a misspelt or incomplete command (an unknown flag,
with the closest one; a flag without its value; a missing argument) prints
``<prog>: error: ...; see `<prog> --help``` and exits with code 2, as argparse does; a value
that cannot be read or is out of range raises `testbed.core.config.ConfigError` naming the
field and the flag (the ``fourcnet`` command prints it and exits with 2).

Earlier releases spelled nested flags with dashes and comma lists (``--terrain-size 30,30``,
``--sim-comms-csp 0.5``) and booleans with a value (``--record false``); `parse` still
accepts those spellings and rewrites them to tyro's (``--terrain.size 30 30``,
``--no-record``), so scripts and study notes written for them keep working.
"""

from __future__ import annotations

import dataclasses
import difflib
import sys
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any, NoReturn, TypeVar

from testbed.core.config import ConfigError, UserError

T = TypeVar("T")

_TRUE = ("true", "yes", "on", "1")
_FALSE = ("false", "no", "off", "0")


@dataclass(frozen=True)
class Leaf:
    """One flag of an arguments dataclass: where its value lives and how it is spelt."""

    attrs: tuple[str, ...]
    """Attribute path from the arguments object (``("trial", "terrain", "size")``)."""
    flag: str
    """tyro's flag (``--terrain.size``); for a bool the positive one (``--record``)."""
    owner: str
    """Name of the dataclass that declares the field (``TerrainConfig``)."""
    tp: Any
    """The field's type, ``Annotated`` stripped."""
    positional: bool = False
    """A positional argument (no flag to rewrite)."""
    append: bool = False
    """A repeatable flag (``tyro.conf.UseAppendAction``): its values are never comma-split."""

    @property
    def name(self) -> str:
        """Return the field name (``size``)."""
        return self.attrs[-1]

    @property
    def negated(self) -> str:
        """Return the negative flag of a bool (``--sim.no-overlap-mapping``)."""
        head, dot, last = self.flag[2:].rpartition(".")
        return f"--{head}{dot}no-{last}"

    @property
    def legacy(self) -> str:
        """Return the dashed spelling of earlier releases (``--terrain-size``)."""
        return self.flag.replace(".", "-")

    @property
    def is_bool(self) -> bool:
        """Return True for a bool field (``--x/--no-x``)."""
        return self.tp is bool

    @property
    def arity(self) -> int | None:
        """Return the number of values of a fixed-length tuple field (None if not one)."""
        tp = _strip_none(self.tp)
        args = typing.get_args(tp)
        if typing.get_origin(tp) is tuple and args and args[-1] is not Ellipsis:
            return len(args)
        return None

    @property
    def splits(self) -> bool:
        """Return True when a comma list (``30,30``) stands for this tuple field's values."""
        tp = _strip_none(self.tp)
        return typing.get_origin(tp) is tuple and not self.append


def _strip_none(tp: Any) -> Any:
    """Return ``X`` of ``X | None`` (else ``tp``)."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        rest = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(rest) == 1:
            return rest[0]
    return tp


def _markers(tp: Any) -> tuple[Any, tuple[Any, ...]]:
    """Return ``(type, metadata)`` of a possibly ``Annotated`` type."""
    if typing.get_origin(tp) is typing.Annotated:
        base, *meta = typing.get_args(tp)
        inner, more = _markers(base)
        return inner, (*meta, *more)
    return tp, ()


@cache
def leaves(cls: type) -> tuple[Leaf, ...]:
    """Return every flag (and positional argument) of arguments dataclass ``cls``."""
    import tyro

    positional = typing.get_args(tyro.conf.Positional[int])[1]
    append = typing.get_args(tyro.conf.UseAppendAction[int])[1]
    out: list[Leaf] = []

    def walk(klass: type, attrs: tuple[str, ...], prefix: str) -> None:
        hints = typing.get_type_hints(klass, include_extras=True)
        for f in dataclasses.fields(klass):
            tp, meta = _markers(hints[f.name])
            name = f.name
            for m in meta:
                if getattr(m, "name", None) is not None and hasattr(m, "prefix_name"):
                    name = m.name
            path = (*attrs, f.name)
            if dataclasses.is_dataclass(tp):
                walk(tp, path, f"{prefix}{name}." if name else prefix)
                continue
            flag = "--" + f"{prefix}{name}".replace("_", "-")
            out.append(
                Leaf(path, flag, klass.__name__, tp, positional in meta, append in meta)
            )

    walk(cls, (), "")
    return tuple(out)


@cache
def _spellings(cls: type) -> dict[str, tuple[Leaf, bool]]:
    """Return ``{flag spelling: (leaf, negative)}``: tyro's, dashed legacy and ``--no-x``."""
    table: dict[str, tuple[Leaf, bool]] = {}
    for leaf in leaves(cls):
        if leaf.positional:
            continue
        for spelling in (leaf.legacy, leaf.flag):
            table[spelling] = (leaf, False)
        if leaf.is_bool:
            for spelling in (leaf.negated.replace(".", "-"), leaf.negated):
                table[spelling] = (leaf, True)
    return table


def _lookup(cls: type, key: str) -> tuple[Leaf, bool] | None:
    return _spellings(cls).get("--" + key[2:].replace("_", "-")) if key.startswith("--") else None


def normalise_argv(argv: Sequence[str], cls: type) -> list[str]:
    """Return ``argv`` in tyro's spelling for arguments dataclass ``cls``.

    Dashed nested flags become dotted (``--terrain-size`` -> ``--terrain.size``), comma
    lists of tuple fields become separate values (``30,30`` -> ``30 30``), a bool flag with a
    value becomes the flag or its negation (``--record false`` -> ``--no-record``), and
    ``--flag=value`` forms are kept or split as tyro needs; anything else, and everything
    after ``--``, passes through unchanged.
    """
    out: list[str] = []
    args = list(argv)
    i = 0
    while i < len(args):
        tok = args[i]
        i += 1
        if tok == "--":
            out.extend(args[i - 1 :])
            break
        key, eq, val = tok.partition("=")
        found = _lookup(cls, key)
        if found is None:
            out.append(tok)
            continue
        leaf, negative = found
        if leaf.is_bool:
            word = val if eq else (args[i] if i < len(args) else "")
            if word.lower() in _TRUE + _FALSE:
                i += 0 if eq else 1
                negative = negative != (word.lower() in _FALSE)
            elif eq:
                out.append(tok)  # tyro names the flag and the bad value
                continue
            out.append(leaf.negated if negative else leaf.flag)
        elif leaf.splits:
            out.append(leaf.flag)
            if eq:
                out.extend(p for p in val.replace(",", " ").split() if p)
            elif i < len(args) and "," in args[i] and not args[i].startswith("--"):
                out.extend(p for p in args[i].replace(",", " ").split() if p)
                i += 1
        else:
            out.append(f"{leaf.flag}={val}" if eq else leaf.flag)
    return out


def given(argv: Sequence[str], cls: type) -> set[tuple[str, ...]]:
    """Return the attribute paths of the fields whose flags appear in ``argv``."""
    out: set[tuple[str, ...]] = set()
    for tok in normalise_argv(argv, cls):
        if tok == "--":
            break
        found = _lookup(cls, tok.partition("=")[0])
        if found is not None:
            out.add(found[0].attrs)
    return out


def flag_overrides(args: Any, argv: Sequence[str], under: str) -> dict[str, Any]:
    """Return the nested dict of the fields of ``args.<under>`` given as flags in ``argv``.

    The values are read from the parsed ``args``; fields left at their default are absent,
    so the dict can be merged over a TOML file's table and resolved again (world presets sit
    beneath both, see `testbed.app.worlds.trial_config`).
    """
    out: dict[str, Any] = {}
    for path in sorted(given(argv, type(args))):
        if path[0] != under:
            continue
        value: Any = args
        for attr in path:
            value = getattr(value, attr)
        cur = out
        for key in path[1:-1]:
            cur = cur.setdefault(key, {})
        cur[path[-1]] = list(value) if isinstance(value, tuple) else value
    return out


def scan(argv: Sequence[str], cls: type, attrs: tuple[str, ...]) -> str | None:
    """Return the last value given in ``argv`` for the one-value flag at ``attrs``, or None.

    For the flags that decide the defaults before parsing (``--config``, ``--world``).
    """
    value = None
    norm = normalise_argv(argv, cls)
    for i, tok in enumerate(norm):
        if tok == "--":
            break
        key, eq, val = tok.partition("=")
        found = _lookup(cls, key)
        if found is not None and found[0].attrs == attrs:
            if eq:
                value = val
            elif i + 1 < len(norm):
                value = norm[i + 1]
    return value


def usage_error(prog: str, message: str) -> NoReturn:
    """Print ``<prog>: error: <message>; see `<prog> --help``` on one line; exit with 2.

    Control characters the user typed (a carriage return in a flag, say) are shown escaped,
    so the message stays one line.
    """
    shown = "".join(
        c if c.isprintable() or c == " " else repr(c)[1:-1] for c in " ".join(message.split("\n"))
    )
    print(f"{prog}: error: {shown}; see `{prog} --help`", file=sys.stderr)
    raise SystemExit(2)


def _leaf_of(cls: type, display: str) -> Leaf | None:
    found = _lookup(cls, display.split(",")[0].split()[0]) if display.startswith("--") else None
    if found is not None:
        return found[0]
    for leaf in leaves(cls):
        if leaf.positional and display.lower() in (leaf.name.lower(), leaf.name.upper()):
            return leaf
    return None


def _where(cls: type, display: str) -> str:
    """Return ``Owner.field (--flag)`` for a flag of ``cls`` (or the flag as given)."""
    leaf = _leaf_of(cls, display)
    return f"{leaf.owner}.{leaf.name} ({leaf.flag})" if leaf is not None else display


_EXPECTED = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


def _shown(arg: Any) -> str:
    """Return how help spells a tyro argument: its flag, or a positional's metavar."""
    if arg.is_positional():
        return getattr(arg.lowered, "metavar", None) or arg.display_name()
    return arg.display_name()


def _on_error(cls: type, prog: str, event: Any) -> None:
    """Turn a tyro parse failure into one line (usage) or a ConfigError (a bad value)."""
    from tyro import _errors as te

    current = sys.exc_info()[1]
    if isinstance(current, UserError):  # a config's own check (__post_init__) said why
        raise current
    if isinstance(event, te.UnrecognizedArgs):
        tokens = list(event.tokens)
        first = next((t for t in tokens if t.startswith("--")), None)
        hint = ""
        if first is not None:
            close = difflib.get_close_matches(first.split("=")[0], sorted(_spellings(cls)), 1, 0.75)
            if close:
                hint = f" (did you mean {_spellings(cls)[close[0]][0].flag}?)"
        usage_error(prog, f"unrecognized arguments: {' '.join(tokens)}{hint}")
    if isinstance(event, te.BadValue):
        flag = event.argument.display_name()
        leaf = _leaf_of(cls, flag)
        if event.reason == "too_few_values":
            n = leaf.arity if leaf is not None else None
            usage_error(prog, f"{flag}: expected {f'{n} values' if n else 'one argument'}")
        usage_error(prog, f"{flag}: takes no value, got {event.offending_value!r}")
    if isinstance(event, te.MissingArgs):
        names = [_shown(a.arg) for a in event.missing_arguments]
        usage_error(prog, f"the following arguments are required: {', '.join(names)}")
    if isinstance(event, te.MissingSubcommand):
        choices = ", ".join(event.subcommand_spec.parser_from_name)
        got = f"invalid choice {event.found_token!r}; " if event.found_token else ""
        usage_error(prog, f"{got}choose a command: {choices}")
    if isinstance(event, te.InvalidChoice):
        where = _where(cls, event.argument.display_name())
        raise ConfigError(f"{where} = {event.value!r}; choose one of {', '.join(event.choices)}")
    if isinstance(event, te.InstantiationFailure):
        if event.argument is None:
            raise ConfigError(event.message)
        display = event.argument.display_name()
        leaf = _leaf_of(cls, display)
        expected = _EXPECTED.get(_strip_none(leaf.tp)) if leaf is not None else None
        why = f"expected {expected} ({event.message})" if expected else event.message
        raise ConfigError(f"{_where(cls, display)}: {why}")


def parse(
    cls: type[T],
    argv: Sequence[str] | None,
    prog: str,
    description: str | None = None,
    default: T | None = None,
) -> T:
    """Return an instance of arguments dataclass ``cls`` from the flags ``argv`` (tyro).

    ``default`` (an instance) supplies the shown defaults, so a TOML file loaded through
    `testbed.core.config.from_dict` and then overridden by flags shows the file's values.
    ``--help`` prints the typed help and exits 0; a misspelt flag exits 2 naming it and the
    closest one; a bad value raises ConfigError naming the field (module docstring).
    """
    import tyro
    from tyro import _errors as te  # pinned tyro (1.0.16): its parse-error hook

    args = normalise_argv(sys.argv[1:] if argv is None else argv, cls)
    if description is not None:  # a docstring: one line per paragraph
        paragraphs = description.strip().split("\n\n")
        description = "\n\n".join(" ".join(p.split()) for p in paragraphs)
    with te.on_parse_error(lambda event: _on_error(cls, prog, event)):
        kwargs: dict[str, Any] = {} if default is None else {"default": default}
        return tyro.cli(cls, args=args, prog=prog, description=description, **kwargs)


Subcommands = typing.Mapping[str, tuple[type, typing.Callable[[Any], int], str]]
"""``{name: (arguments class, run function, help line)}`` of a command with subcommands."""


def dispatch(
    argv: Sequence[str],
    prog: str,
    commands: Subcommands,
    help_text: str,
    describe: typing.Callable[[type, str], str | None] = lambda cls, line: cls.__doc__,
) -> int:
    """Run ``prog COMMAND ...`` (``argv[0]`` names one of ``commands``); return its exit code.

    No command or ``-h`` prints ``help_text`` (no command then exits 2 naming the commands);
    an unknown command exits 2 naming the choices. The command's flags are parsed with
    `parse`, its ``--help`` described by ``describe(arguments class, help line)``.
    """
    if not argv or argv[0] in ("-h", "--help"):
        print(help_text)
        if not argv:
            usage_error(prog, f"give a command: {', '.join(commands)}")
        return 0
    if argv[0] not in commands:
        usage_error(prog, f"invalid choice {argv[0]!r}; choose a command: {', '.join(commands)}")
    cls, run, line = commands[argv[0]]
    args = parse(cls, argv[1:], prog=f"{prog} {argv[0]}", description=describe(cls, line))
    return int(run(args))
