"""Bad input anywhere stops before any work with one line naming the setting: a property test.

Configs (as dicts and as TOML files) and ``--set`` overrides are generated from valid ones by
replacing, adding and removing settings with values of every kind: extreme floats (1e-320,
5e-324, 1e308, inf, nan), huge integers, wrong types, unknown keys and sections, malformed
overrides. Each is either accepted (and then fits this machine or is refused by name), or
refused with a :class:`ConfigError` of one line that names the dotted setting; through the
command line the refusal is one line on stderr, exit code 2, no traceback. Nothing here runs
the engine.
"""

from __future__ import annotations

import json
import math
import re

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from granflow.cli import app
from granflow.config import CELL_MODELS, SECTIONS, Config, load_config
from granflow.errors import ConfigError
from granflow.flows import preflight
from granflow.sections import SECTION_NAMES

VALID = {
    "couette": {
        "cell": {"kind": "couette", "particles": 150, "length": 30.0, "wall": "B",
                 "normal_stress": 0.005, "start_solid_fraction": 0.5},
        "run": {"seed": 2, "settle": 60, "average": 60, "strips": 10},
    },
    "couette-gap": {
        "cell": {"kind": "couette", "particles": 100, "length": 20.0, "wall": "A", "gap": 20.0},
        "run": {"settle": 10, "average": 10},
    },
    "box": {
        "cell": {"kind": "box", "particles": 200, "solid_fraction": 0.4},
        "run": {"settle": 10, "average": 20, "sample_every": 0.5},
    },
}  # fmt: skip
KEYS = sorted(
    {f"cell.{k}" for model in CELL_MODELS.values() for k in model.model_fields}
    | {f"{s}.{k}" for s, model in SECTIONS.items() for k in model.model_fields}
)
UNKNOWN = ["run.bogus", "cell.bogus", "bogus.key", "measure.Every", "output.gsd"]
EXTREMES = [1e-320, 5e-324, -1e-320, 2.2250738585072014e-308, 1e-300, 1e308,
            1.7976931348623157e308, -1e308, 0.0, -0.0, math.inf, -math.inf, math.nan,
            1e-100, 1e100, 2**63, 2**64, -(2**63) - 1, 10**30, 0, 1, -1]  # fmt: skip

scalars = st.one_of(
    st.sampled_from(EXTREMES),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=0.0, max_value=1.0),  # plausible values, so that many are accepted
    st.floats(min_value=1.0, max_value=1e3),
    st.integers(min_value=0, max_value=2000),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["A", "b", "box", "couette", "chute", "inf", "nan", ""]),
)
values = st.one_of(
    scalars,
    st.lists(scalars, max_size=3),
    st.dictionaries(st.text(max_size=4), scalars, max_size=2),
)
keys = st.sampled_from(KEYS + UNKNOWN)  # mostly known settings, some unknown ones


def toml_text(value):
    """``value`` as the right-hand side of an override (TOML, as a user would type it)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):  # a bare word, or quoted (JSON's escapes are TOML's)
        return value if value.isidentifier() else json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(toml_text(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_text(v)}" for k, v in value.items()) + "}"


@st.composite
def cases(draw):
    """A config dict (from a valid one, mutated) and a list of overrides."""
    base = draw(st.sampled_from(sorted(VALID)))
    data = {section: dict(table) for section, table in VALID[base].items()}
    for _ in range(draw(st.integers(0, 3))):
        section, _, key = draw(keys).partition(".")
        table = data.setdefault(section, {})
        if not isinstance(table, dict):
            continue
        if draw(st.integers(0, 9)) == 0:  # a whole section replaced by a value
            data[section] = draw(scalars)
        elif draw(st.booleans()) and key in table:
            del table[key]
        else:
            table[key] = draw(values)
    overrides = []
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["setting"] * 6 + ["remove", "junk"]))
        if kind == "setting":
            overrides.append(f"{draw(keys)}={toml_text(draw(values))}")
        elif kind == "remove":
            overrides.append(f"{draw(keys)}=none")
        else:
            overrides.append(draw(st.text(max_size=12)))
    return data, overrides


SETTING = re.compile(r"^[A-Za-z_][\w]*(\.[\w]+)?$")


def assert_names_a_setting(err: ConfigError, overrides):
    """One line naming a dotted setting (or a section, or the malformed override itself)."""
    message = str(err)
    assert message and "\n" not in message and "Traceback" not in message, message
    if err.key is not None:
        assert SETTING.match(err.key), (err.key, message)
        section = err.key.partition(".")[0]
        assert err.key in message or f"[{section}]" in message, (err.key, message)
    else:  # only a malformed override has no setting to name: then it is quoted
        assert any(repr(o) in message for o in overrides), message


def check_case(data, overrides):
    try:
        config = load_config(data, overrides)
    except ConfigError as err:
        assert_names_a_setting(err, overrides)
        return
    assert isinstance(config, Config)
    # accepted: the same settings load again from the TOML written for the run
    assert load_config(Config.from_toml(config.to_toml())) == config
    # and before any work starts, the system either fits a machine or is refused by name
    for memory in (None, 10**6):
        try:
            preflight(config, memory=memory)
        except ConfigError as err:
            assert err.key == "cell.particles" and str(err).startswith("cell.particles = ")


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_a_config_is_accepted_or_refused_in_one_line_naming_the_setting(case):
    check_case(*case)


@pytest.mark.parametrize("key", KEYS + UNKNOWN)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(base=st.sampled_from(sorted(VALID)), value=values, how=st.sampled_from(["dict", "set"]))
def test_any_value_of_one_setting_is_accepted_or_refused_by_name(key, base, value, how):
    # one setting at a time, so that every one meets the extremes
    data = {section: dict(table) for section, table in VALID[base].items()}
    if how == "set":
        check_case(data, [f"{key}={toml_text(value)}"])
    else:
        section, _, name = key.partition(".")
        data.setdefault(section, {})[name] = value
        check_case(data, [])


def toml_config(data):
    """``data`` as TOML, or None where TOML cannot hold it (a None value, a key at the top)."""
    try:
        return tomli_w.dumps(data)
    except (TypeError, ValueError):
        return None


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow,
          HealthCheck.function_scoped_fixture])  # fmt: skip
@given(cases())
def test_the_command_line_accepts_or_exits_2_with_one_line(tmp_path, case):
    data, overrides = case
    text = toml_config(data)
    if text is None:
        return
    path = tmp_path / "c.toml"
    path.write_text(text)
    sets = [arg for o in overrides for arg in ("--set", o)]
    result = CliRunner().invoke(app, ["check", str(path), *sets])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    if result.exit_code == 0:
        printed = load_config(Config.from_toml(result.stdout))
        assert printed == load_config(path, overrides)
        return
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.output
    # the same config is refused by `granflow run` too, in the same line, before any work
    out = tmp_path / "out"
    run = CliRunner().invoke(app, ["run", str(path), "-o", str(out), "--no-progress", *sets])
    assert run.exit_code == 2, run.output
    assert run.stderr.strip().splitlines() == lines
    assert not out.exists()


@pytest.mark.parametrize(
    ("override", "key"),
    [
        # underflow: subnormal numbers have lost their precision
        ("material.restitution=1e-320", "material.restitution"),
        ("cell.length=5e-324", "cell.length"),
        ("run.tc=1e-320", "run.tc"),
        # overflow: scales whose squares leave float64's range
        ("cell.wall_speed=1e308", "cell.wall_speed"),
        ("cell.normal_stress=1e308", "cell.normal_stress"),
        ("cell.normal_stress=1e-300", "cell.normal_stress"),
        ("measure.velocity_x_max=1e308", "measure.velocity_x_max"),
        # lengths whose cell grid could not be held
        ("cell.start_solid_fraction=1e-300", "cell.start_solid_fraction"),
        ("run.settle=1e308", "run.settle"),
        ("run.average=1e13", "run.average"),
        # the averaging phase spans no collision, or takes no sample
        ("run.average=1e-300", "run.sample_every"),
        ("run.sample_every=100", "run.sample_every"),
        ("run.sample_every=1e-300", "run.sample_every"),
        ("measure.every=1e-300", "measure.every"),
        ("output.checkpoint_every=1e-320", "output.checkpoint_every"),
        ("output.gsd_every=1e-9", "output.gsd_every"),
        ("run.control_every=1e-9", "run.control_every"),
        # sizes
        ("measure.pair_bins=100000000000", "measure.pair_bins"),
        ("cell.particles=100000000000", "cell.particles"),
    ],
)
def test_extreme_values_name_the_setting_and_its_range(override, key):
    with pytest.raises(ConfigError) as info:
        load_config(VALID["couette"], [override])
    assert info.value.key == key, str(info.value)
    message = str(info.value)
    assert message.startswith(f"{key} = ") and "must be" in message, message


def test_a_fixed_gap_or_length_too_large_for_the_cell_grid_is_refused():
    for overrides, key in (
        (["cell.length=1e308"], "cell.length"),
        (["cell.gap=1e300"], "cell.gap"),
        (["cell.length=1e12", "cell.gap=1e12"], "cell.length"),
    ):
        with pytest.raises(ConfigError) as info:
            load_config(VALID["couette-gap"], overrides)
        assert info.value.key == key, str(info.value)
        assert "cell grid" in str(info.value)
    for overrides, key in (
        (["cell.solid_fraction=1e-300"], "cell.solid_fraction"),
        (["cell.solid_fraction=3e-308"], "cell.solid_fraction"),
        (["cell.aspect=1e-300"], "cell.aspect"),
        (["cell.aspect=3e-308", "cell.solid_fraction=3e-308"], "cell.solid_fraction"),
    ):
        with pytest.raises(ConfigError) as info:
            load_config(VALID["box"], overrides)
        assert info.value.key == key, str(info.value)


def test_a_system_larger_than_the_memory_is_refused_before_it_is_built():
    config = load_config(VALID["box"], ["cell.particles=10000000"])
    need = preflight(config, memory=10**12)
    assert 1e9 < need < 1e10  # about 250 bytes a disk
    with pytest.raises(ConfigError) as info:
        preflight(config, memory=need - 1)
    assert info.value.key == "cell.particles"
    assert "GB" in str(info.value) and "\n" not in str(info.value)


def test_command_line_mistakes_are_one_line_with_exit_code_2(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(tomli_w.dumps(VALID["box"]))
    for args in (
        ["run"],
        ["run", str(path)],
        ["run", str(path), "-o"],
        ["run", str(path), "-o", str(tmp_path / "o"), "--bogus"],
        ["check", str(path), "--set"],
        ["bogus"],
        ["bench", "--quick=3"],
    ):
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 2, (args, result.output)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (args, result.stderr)


def test_every_section_is_reachable_by_the_generated_keys():
    sections = {k.partition(".")[0] for k in KEYS}
    assert sections == set(SECTION_NAMES)
