"""Config validation, messages, overrides, round trips and the docs table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granflow.config import (
    CELL_MODELS,
    CLOSE_PACKING,
    SECTIONS,
    BoxCell,
    Config,
    CouetteCell,
    Material,
    docs_table,
    load_config,
    parse_override,
    square_lattice,
)
from granflow.errors import ConfigError, GranflowError
from granflow.sections import DEFAULT_AVERAGE_STRAIN, DEFAULT_SETTLE_STRAIN, DEFAULT_TC_RELATIVE

BOX = {"kind": "box", "particles": 400, "solid_fraction": 0.5}
COUETTE = {"kind": "couette", "particles": 400, "wall": "A", "normal_stress": 0.05}
CHUTE = {"kind": "chute", "particles": 400, "angle": 25.0, "floor": "bumpy",
         "floor_spacing": 3.0}  # fmt: skip
SHEAR = {"kind": "shear", "particles": 400, "solid_fraction": 0.5, "shear_rate": 1.0}


def box(**cell):
    return {"cell": {**BOX, **cell}}


def couette(**cell):
    return {"cell": {**COUETTE, **cell}}


def chute(**cell):
    return {"cell": {**CHUTE, **cell}}


def shear(**cell):
    return {"cell": {**SHEAR, **cell}}


def error_of(data, overrides=()) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_config(data, overrides)
    message = str(info.value)
    assert "\n" not in message
    return info.value


def test_defaults_are_the_papers_fully_rough_rule():
    cfg = load_config(couette())
    m = cfg.material
    assert m.restitution == 0.6
    assert m.tangential_restitution == 0.0
    assert m.friction == math.inf
    assert m.inertia == 0.5
    assert m.wall_restitution == 0.8
    assert m.wall_tangential_restitution == 0.0
    assert m.wall_friction == math.inf
    assert cfg.cell.length == 60.0
    assert cfg.cell.start_solid_fraction == 0.5
    assert cfg.run.seed == 1 and cfg.run.progress is True
    # the TC guard: relative to Enskog's collision time unless a fixed tc is given
    assert cfg.run.tc is None and cfg.run.tc_relative is None
    assert cfg.run.tc_relative_or_default == DEFAULT_TC_RELATIVE
    assert cfg.run.settle_strain == DEFAULT_SETTLE_STRAIN
    assert cfg.run.average_strain == DEFAULT_AVERAGE_STRAIN
    assert cfg.output.gsd_every == 0.0 and cfg.measure.velocity_bins == 40


def test_error_types():
    err = error_of(box(solid_fraction=-1.0))
    assert isinstance(err, ValueError) and isinstance(err, GranflowError)
    assert err.key == "cell.solid_fraction"


# Every bounded key with values just outside its range (and a wrong type).
OUT_OF_RANGE = [
    ("box", "cell.particles", [1, 50_000_001, 10.0]),
    ("box", "cell.solid_fraction", [0.0, -0.1, 0.86, 0.95, "half"]),
    ("box", "cell.aspect", [0.0, -1.0, math.inf]),
    ("box", "cell.temperature", [0.0, -1.0]),
    ("couette", "cell.particles", [0, -5, 50_000_001]),
    ("couette", "cell.length", [0.0, -3.0, 1.0, math.nan]),
    ("couette", "cell.wall", ["C", 1]),
    ("couette", "cell.normal_stress", [0.0, -1.0, math.inf]),
    ("couette", "cell.normal_stress_paper", [0.0, -1.0, math.inf]),
    ("couette", "cell.gap", [2.0, 1.0, -3.0]),
    ("couette", "cell.start_solid_fraction", [0.0, 0.9, 1.5]),
    ("couette", "cell.wall_speed", [0.0, -1.0]),
    ("chute", "cell.particles", [0, -5, 50_000_001]),
    ("chute", "cell.length", [0.0, -3.0, 1.0, math.nan]),
    ("chute", "cell.angle", [0.0, 90.0, -5.0, 180.0, math.inf, "steep"]),
    ("chute", "cell.floor", ["C", "none", 1]),
    ("chute", "cell.floor_spacing", [1.99, 0.0, -3.0, 100.0]),
    ("chute", "cell.floor_restitution", [0.0, 1.01]),
    ("chute", "cell.start_solid_fraction", [0.0, 0.9, 1.5]),
    ("chute", "cell.strip_height", [2.0, -1.0]),
    ("shear", "cell.particles", [1, 50_000_001]),
    ("shear", "cell.solid_fraction", [0.0, 0.86, 0.95]),
    ("shear", "cell.aspect", [0.0, -1.0, math.inf, 0.01, 100.0]),
    ("shear", "cell.shear_rate", [0.0, -1.0, math.inf, math.nan]),
    ("box", "material.restitution", [0.0, 1.5, -0.2]),
    ("box", "material.tangential_restitution", [-1.01, 1.01]),
    ("box", "material.friction", [-0.1, -math.inf, math.nan]),
    ("box", "material.inertia", [0.0, 1.01]),
    ("box", "material.wall_restitution", [0.0, 1.2]),
    ("box", "material.wall_tangential_restitution", [-2.0, 2.0]),
    ("box", "material.wall_friction", [-1.0]),
    ("box", "run.seed", [-1, 2**63, 1.5]),
    ("box", "run.settle", [-1.0, math.inf]),
    ("box", "run.average", [0.0, -1.0]),
    ("box", "run.sample_every", [0.0]),
    ("box", "run.sample_strain", [0.0, -1.0]),
    ("box", "run.sample_time", [0.0, -1.0, math.inf]),
    ("box", "run.settle_strain", [-1.0, math.inf]),
    ("box", "run.average_strain", [-1.0, math.nan]),
    ("box", "run.settle_limit", [0.5, 0.0, 1001.0, math.nan]),
    ("box", "run.average_limit", [0.99, -1.0, math.inf]),
    ("box", "run.tc_relative", [-0.1]),
    ("box", "run.control_memory_strain", [0.0, -1.0]),
    ("box", "run.strips", [0, 10_001, 2.5]),
    ("box", "run.tc", [-0.1]),
    ("box", "run.control_every", [0.0]),
    ("box", "run.control_gain", [0.0, 101.0]),
    ("box", "run.control_memory", [0.0, -1.0]),
    ("box", "run.progress", [1, "yes"]),
    ("box", "output.gsd_every", [-1.0]),
    ("box", "output.snapshot", [0]),
    ("box", "output.checkpoint_every", [0.0]),
    ("box", "output.checkpoint_seconds", [0.0, -1.0, math.inf, math.nan]),
    ("box", "measure.every", [0.0, -1.0]),
    ("box", "measure.velocity_bins", [0]),
    ("box", "measure.velocity_x_max", [0.0]),
    ("box", "measure.angle_bins", [1]),
    ("box", "measure.pair_bins", [0]),
    ("box", "measure.pair_r_max", [2.0, 1.0]),
    ("box", "measure.bulk_margin", [-0.1, 0.5]),
]
CASES = [(kind, key, v) for kind, key, values in OUT_OF_RANGE for v in values]


@pytest.mark.parametrize(("kind", "key", "value"), CASES, ids=[f"{k}={v!r}" for _, k, v in CASES])
def test_out_of_range_names_the_setting(kind, key, value):
    section, name = key.split(".")
    data = {"box": box, "couette": couette, "chute": chute, "shear": shear}[kind]()
    data.setdefault(section, {})[name] = value
    err = error_of(data)
    assert key in str(err)
    assert err.key == key
    assert "must be" in str(err) or "above" in str(err)


def test_every_key_is_covered():
    covered = {(kind, key) for kind, key, _ in OUT_OF_RANGE}
    for kind, model in CELL_MODELS.items():
        for name in model.model_fields:
            if name != "kind":
                assert (kind, f"cell.{name}") in covered
    for section, model in SECTIONS.items():
        for name in model.model_fields:
            assert ("box", f"{section}.{name}") in covered


def test_range_message_form():
    msg = str(error_of({**box(), "material": {"restitution": 1.5}}))
    assert msg == "material.restitution = 1.5 is out of range: must be in (0, 1]"
    assert "must be an integer in [1, 10000]" in str(error_of({**box(), "run": {"strips": 0}}))


def test_several_errors_on_one_line():
    err = error_of({**box(), "material": {"restitution": 2.0, "inertia": 0.0}})
    assert "material.restitution" in str(err) and "material.inertia" in str(err)
    assert err.key == "material.restitution"


def test_direct_construction_raises_config_error():
    with pytest.raises(ConfigError, match=r"material\.inertia = 2"):
        Material(inertia=2.0)
    with pytest.raises(ConfigError, match=r"cell\.wall"):
        Config.model_validate(couette(wall="Z"))
    assert Config.model_validate(couette()) == load_config(couette())


def test_unknown_keys():
    msg = str(error_of(box(foo=1)))
    assert msg.startswith("unknown setting cell.foo (allowed: kind, particles, solid_fraction")
    assert "unknown setting run.bogus" in str(error_of({**box(), "run": {"bogus": 1}}))
    assert "unknown section [extra]" in str(error_of({**box(), "extra": {}}))
    # A couette key in a box cell is unknown there.
    assert "unknown setting cell.wall" in str(error_of(box(wall="A")))


def test_cell_kind():
    assert (
        'cell.kind = "annulus" is not valid: must be one of "box", "couette", "chute", "shear"'
        in str(error_of(box(kind="annulus")))
    )
    assert "missing setting cell.kind" in str(error_of({"cell": {"particles": 10}}))
    assert "missing section [cell]" in str(error_of({}))
    assert load_config(box(kind="BOX")).cell.kind == "box"


def test_missing_required_setting():
    data = box()
    del data["cell"]["solid_fraction"]
    msg = str(error_of(data))
    assert msg == "missing setting cell.solid_fraction (must be a number in (0, 0.85])"


@pytest.mark.parametrize(
    "extra",
    [{"gap": 30.0}, {"normal_stress": None}, {"normal_stress_paper": 1e-4},
     {"normal_stress": None, "normal_stress_paper": 1e-4, "gap": 30.0}],
)  # fmt: skip
def test_exactly_one_of_gap_and_normal_stress(extra):
    data = couette(**extra)
    if extra.get("normal_stress", 1) is None:
        del data["cell"]["normal_stress"]
    msg = str(error_of(data))
    assert msg == (
        "cell: give exactly one of normal_stress (stress control), normal_stress_paper "
        "(the same in the paper's unit) or gap (fixed gap)"
    )


def test_gap_smaller_than_a_diameter():
    data = couette(gap=1.5)
    del data["cell"]["normal_stress"]
    msg = str(error_of(data))
    assert msg.startswith("cell.gap = 1.5 is out of range: must be > 2")


def test_too_many_disks_for_a_fixed_gap():
    data = couette(particles=1000, gap=10.0)
    del data["cell"]["normal_stress"]
    err = error_of(data)
    assert err.key == "cell.gap" and "close packing" in str(err)
    # Below close packing, but a square-lattice start cannot hold them: at most 29 x 29 = 841
    # (30 columns would sit exactly a diameter apart, which the start's 1e-9 margin refuses).
    data["cell"]["gap"] = 60.0
    err = error_of(data)
    assert err.key == "cell.gap" and "at most 841" in str(err)
    data["cell"]["gap"] = 80.0
    assert load_config(data).cell.start_height == 80.0


def test_start_must_fit():
    err = error_of(couette(particles=1))  # H0 = pi / (60 * 0.5) < 2
    assert err.key == "cell.start_solid_fraction" and "less than a diameter" in str(err)
    err = error_of(couette(start_solid_fraction=0.8))  # denser than a square lattice
    assert err.key == "cell.start_solid_fraction" and "pi/4" in str(err)
    assert error_of(couette(length=1.5)).key == "cell.length"
    assert error_of(box(particles=2, aspect=0.05)).key == "cell.aspect"


def test_start_density_limits():
    msg = str(error_of(box(solid_fraction=0.86)))
    assert "cell.solid_fraction = 0.86" in msg
    assert "0.85 is the highest start density" in msg and "0.9069" in msg
    msg = str(error_of(box(solid_fraction=0.92)))
    assert "above close packing" in msg and "0.9069" in msg and "0.85" in msg
    assert "above close packing" in str(error_of(box(solid_fraction=CLOSE_PACKING)))
    assert load_config(box(solid_fraction=0.85)).cell.solid_fraction == 0.85


def test_geometry_helpers():
    cell = load_config(box(particles=400, solid_fraction=0.5, aspect=2.0)).cell
    assert isinstance(cell, BoxCell)
    assert cell.lx == pytest.approx(math.sqrt(400 * math.pi / (0.5 * 2.0)))
    assert cell.ly == pytest.approx(2.0 * cell.lx)
    assert 400 * math.pi / cell.area == pytest.approx(0.5)
    cell = load_config(couette(particles=600, length=40.0, start_solid_fraction=0.4)).cell
    assert isinstance(cell, CouetteCell) and cell.stress_control
    assert cell.start_height == pytest.approx(600 * math.pi / (40.0 * 0.4))
    lat = cell.start_lattice
    assert lat.columns * lat.rows >= 600 and lat.spacing >= 2.0


@settings(max_examples=200, deadline=None)
@given(
    n=st.integers(1, 300),
    length=st.floats(0.5, 200.0),
    height=st.floats(0.5, 200.0),
)
def test_square_lattice_is_the_best_grid(n, length, height):
    lat = square_lattice(n, length, height)
    assert lat.columns * lat.rows >= n and lat.rows == math.ceil(n / lat.columns)
    best = max(min(length / c, height / math.ceil(n / c)) for c in range(1, n + 1))
    assert lat.spacing == pytest.approx(best)


def test_wall_is_case_insensitive():
    assert load_config(couette(wall="b")).cell.wall == "B"


def test_numpy_scalars_are_accepted():
    cfg = load_config(box(particles=np.int64(100), solid_fraction=np.float64(0.3)))
    assert cfg.cell.particles == 100 and type(cfg.cell.particles) is int


def test_overrides_parse_toml_values():
    cfg = load_config(
        couette(),
        [
            "cell.particles=500",
            "material.restitution=0.9",
            "material.friction=0.5",
            "material.wall_friction=inf",
            "cell.wall=b",
            "run.progress=false",
            "run.seed = 7",
            "output.snapshot=true",
            "run.tc=1e-3",
        ],
    )
    assert cfg.cell.particles == 500 and cfg.material.restitution == 0.9
    assert cfg.material.friction == 0.5 and cfg.material.wall_friction == math.inf
    assert cfg.cell.wall == "B" and cfg.run.progress is False and cfg.run.seed == 7
    assert cfg.run.tc == 1e-3
    assert parse_override("cell.wall=A") == ("cell", "wall", "A")
    assert parse_override('cell.wall="A"') == ("cell", "wall", "A")
    assert parse_override("material.friction=-inf") == ("material", "friction", -math.inf)


def test_tc_and_tc_relative_exclude_each_other():
    # a fixed duration or one relative to Enskog's collision time, not both; the message
    # names the setting, on one line
    with pytest.raises(ConfigError) as info:
        load_config(couette(), ["run.tc=1e-6", "run.tc_relative=1e-3"])
    assert info.value.key == "run.tc" and "run.tc_relative" in str(info.value)
    assert "\n" not in str(info.value)
    fixed = load_config(couette(), ["run.tc=1e-6"]).run
    assert fixed.tc == 1e-6 and fixed.tc_relative_or_default is None
    relative = load_config(couette(), ["run.tc_relative=1e-3"]).run
    assert relative.tc is None and relative.tc_relative_or_default == 1e-3


def test_override_switches_mode_and_kind():
    cfg = load_config(couette(), ["cell.normal_stress=none", "cell.gap=40"])
    assert cfg.cell.gap == 40.0 and not cfg.cell.stress_control
    overrides = ["cell.kind=couette", "cell.solid_fraction=none", "cell.wall=A", "cell.gap=60"]
    cfg = load_config(box(), overrides)
    assert cfg.cell.kind == "couette" and cfg.cell.gap == 60.0


@pytest.mark.parametrize(
    ("override", "key"),
    [("cell.foo=1", "cell.foo"), ("run.speed=2", "run.speed"), ("nope.x=1", "nope.x")],
)
def test_override_of_unknown_key(override, key):
    err = error_of(box(), [override])
    assert key in str(err) and override in str(err)


@pytest.mark.parametrize("override", ["restitution=1", "material.restitution", "a.b.c=1"])
def test_malformed_override(override):
    assert "section.key=value" in str(error_of(box(), [override]))


def test_override_value_is_validated():
    assert error_of(box(), ["material.restitution=2"]).key == "material.restitution"
    assert error_of(box(), ["run.strips=many"]).key == "run.strips"


def roundtrip_configs():
    yield load_config(box())
    yield load_config(
        box(aspect=0.5, temperature=2.0),
        ["material.friction=0.25", "material.tangential_restitution=-0.3", "run.progress=false"],
    )
    yield load_config(couette(wall="B"))
    c = couette(gap=50.0, particles=300)
    del c["cell"]["normal_stress"]
    yield load_config(c)


@pytest.mark.parametrize("cfg", list(roundtrip_configs()))
def test_toml_round_trip(cfg, tmp_path):
    path = tmp_path / "run.toml"
    path.write_text(cfg.to_toml())
    again = load_config(path)
    assert again == cfg
    assert load_config(cfg.to_dict()) == cfg
    assert Config.from_toml(cfg.to_toml()) == cfg
    assert cfg.with_overrides([]) == cfg


def test_to_dict_and_flat():
    cfg = load_config(couette())
    d = cfg.to_dict()
    assert d["material"]["friction"] == math.inf and isinstance(d["material"]["friction"], float)
    assert "gap" not in d["cell"]
    flat = cfg.flat()
    assert flat["material.restitution"] == 0.6 and flat["cell.wall"] == "A"
    assert "cell.gap" not in flat
    assert all(type(v) in (str, int, float, bool) for v in flat.values())


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[cell\nkind = 1")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_config(bad)
    good = tmp_path / "inf.toml"
    good.write_text(
        '[cell]\nkind = "box"\nparticles = 50\nsolid_fraction = 0.3\n[material]\nfriction = inf\n'
    )
    assert load_config(good).material.friction == math.inf


def test_docs_table_lists_every_setting():
    table = docs_table()
    lines = table.strip().splitlines()
    assert lines[0] == "| key | default | allowed | description |"
    for model in CELL_MODELS.values():
        for name in model.model_fields:
            assert f"`cell.{name}`" in table
    for section, model in SECTIONS.items():
        for name, field in model.model_fields.items():
            assert f"`{section}.{name}`" in table
            assert field.description
    n_settings = 1 + sum(len(m.model_fields) - 1 for m in CELL_MODELS.values())
    n_settings += sum(len(m.model_fields) for m in SECTIONS.values())
    assert len(lines) == 2 + n_settings
    assert all(line.startswith("| `") and line.endswith(" |") for line in lines[2:])
