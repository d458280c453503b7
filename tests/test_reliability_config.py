"""Issue 13, property tests: random values for every TrialConfig field, given as a dict
(`from_dict`), as command-line flags or in a TOML file, give a config whose numbers are all
finite or a ConfigError (or, for a flag tyro cannot even read, a one-line usage error with
exit code 2), never another exception. Parsing only: no trial runs."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import tempfile
import typing
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from testbed.app.run_cli import RunArgs, parse_trial_args
from testbed.app.trial import TrialConfig
from testbed.core.cli import leaves
from testbed.core.config import ConfigError, check_range, from_dict


def _leaves(cls: type, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """Return the path of every non-dataclass field of ``cls``, nested fields included."""
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            out += _leaves(hints[f.name], (*prefix, f.name))
        else:
            out.append((*prefix, f.name))
    return out


LEAVES = _leaves(TrialConfig)
NASTY = ["nan", "NaN", "inf", "-inf", "1e400", "-1e400", "", " ", "-1", "0", "1,2", "nan,15"]
NASTY += ["true", "none", "1e-400", "99999999999999999999999", "0x10", "1_000", "[1]", "{}"]
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.text(max_size=8),
    st.sampled_from(NASTY),
    st.none(),
    st.booleans(),
    st.lists(st.one_of(st.floats(), st.integers(), st.text(max_size=3)), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)
TEXT = st.one_of(st.sampled_from(NASTY), st.text(max_size=8), st.floats().map(repr))
TOML_VALUES = ["nan", "inf", "-inf", "-1", "0", "1e308", "9223372036854775807", '"x"', "[]"]
TOML_VALUES += ["[1, 2]", "[nan, 15]", "{a = 1}", "true", "1979-05-27", "2.5", '"nan"']
PROPERTY = settings(
    max_examples=150, deadline=None, database=None, suppress_health_check=list(HealthCheck)
)


def _run_config(argv: list[str]) -> TrialConfig | None:
    """Return the trial config of ``fourcnet run ARGV``, or None for a ConfigError or a
    usage error (exit code 2 after one line naming the command)."""
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            return parse_trial_args(RunArgs, argv, "fourcnet run")[1]
    except ConfigError:
        return None
    except SystemExit as exc:
        lines = err.getvalue().splitlines()
        assert exc.code == 2 and len(lines) == 1 and lines[0].startswith("fourcnet run: error:")
        return None


def _nest(pairs) -> dict:
    """Return the nested dict that sets each ``(path, value)`` of ``pairs``."""
    out: dict = {}
    for path, value in pairs:
        cur = out
        for key in path[:-1]:
            if not isinstance(cur.get(key), dict):
                cur[key] = {}
            cur = cur[key]
        cur[path[-1]] = value
    return out


def _assert_finite(cfg) -> None:
    """Assert that every number in the (nested) config is finite."""
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            _assert_finite(v)
            continue
        for x in v if isinstance(v, tuple) else (v,):
            if isinstance(x, float):
                assert math.isfinite(x), f"{type(cfg).__name__}.{f.name} = {v!r} was accepted"


def _flag(path: tuple[str, ...]) -> str:
    return "--" + "-".join(path).replace("_", "-")


def test_every_field_is_a_flag_of_fourcnet_run():
    assert len(LEAVES) > 40 and ("sim", "comms", "csp") in LEAVES
    flags = {leaf.attrs[1:]: leaf.flag for leaf in leaves(RunArgs) if leaf.attrs[0] == "trial"}
    assert set(flags) == set(LEAVES)
    assert flags[("sim", "comms", "csp")] == "--sim.comms.csp" and flags[("seed",)] == "--seed"


@PROPERTY
@given(st.lists(st.tuples(st.sampled_from(LEAVES), VALUES), min_size=1, max_size=3))
def test_from_dict_gives_a_finite_config_or_a_config_error(pairs):
    try:
        cfg = from_dict(TrialConfig, _nest(pairs))
    except ConfigError:
        return
    _assert_finite(cfg)


@PROPERTY
@given(st.lists(st.tuples(st.sampled_from(LEAVES), TEXT), min_size=1, max_size=3))
def test_cli_flags_give_a_finite_config_or_a_config_error(pairs):
    cfg = _run_config([f"{_flag(p)}={v}" for p, v in pairs])
    if cfg is not None:
        _assert_finite(cfg)


@PROPERTY
@given(st.lists(st.tuples(st.sampled_from(LEAVES), st.sampled_from(TOML_VALUES)), min_size=1))
def test_toml_files_give_a_finite_config_or_a_config_error(pairs):
    tables: dict[tuple[str, ...], list[str]] = {}
    for path, value in pairs:
        tables.setdefault(path[:-1], []).append(f"{path[-1]} = {value}")
    text = "\n".join(
        (f"[{'.'.join(t)}]\n" if t else "") + "\n".join(lines) for t, lines in tables.items()
    )
    with tempfile.TemporaryDirectory() as tmp:
        toml = Path(tmp) / "trial.toml"
        toml.write_text(text)
        cfg = _run_config(["--config", str(toml)])
    if cfg is not None:
        _assert_finite(cfg)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, True, "3", None])
def test_check_range_rejects_nan_inf_and_non_numbers(bad):
    with pytest.raises(ConfigError, match=r"X\.f = .* allowed \[0, 1\]"):
        check_range("X", "f", bad, 0, 1)
