"""Checkpoints: a portable file (zip of JSON and .npy, no pickle) that round-trips any
experiment exactly and refuses, in one line naming the file, anything it cannot trust."""

from __future__ import annotations

import hashlib
import io
import json
import math
import pickle
import random
import struct
import warnings
import zipfile

import numpy as np
import pytest
import tomli_w
import xarray as xr
from typer.testing import CliRunner

import granflow
from granflow import checkpoint
from granflow.cli import app
from granflow.config import load_config
from granflow.errors import CheckpointError, GranflowError
from granflow.flows import make_run
from granflow.flows.base import load_checkpoint
from granflow.flows.box import BoxRun
from granflow.flows.couette import CouetteRun
from granflow.simulation import Simulation

BOX = {
    "cell": {"kind": "box", "particles": 60, "solid_fraction": 0.3},
    "run": {"seed": 4, "settle": 3, "average": 6, "sample_every": 0.5},
}
COUETTE = {
    "cell": {"kind": "couette", "particles": 100, "length": 20.0, "wall": "A",
             "normal_stress": 0.005},
    "run": {"seed": 5, "settle": 6, "average": 8, "strips": 5},
    "output": {"checkpoint_every": 4, "snapshot": False},
}  # fmt: skip


def partly_run(data, stop_at):
    """An experiment stopped in its averaging phase, at ``stop_at`` collisions per particle."""
    exp = make_run(load_config(data))
    end = exp.average_end
    exp.average_end = stop_at
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exp.run()
    exp.average_end = end
    return exp


@pytest.fixture(scope="module")
def couette_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "checkpoint.gfc"
    exp = partly_run(COUETTE, 10.0)
    exp.save_checkpoint(path)
    return exp, path


def assert_same(a, b, path="exp", seen=None):
    """The same object tree: types, values bit for bit (nan equal to nan), sharing aside."""
    seen = set() if seen is None else seen
    if id(a) in seen:  # a cycle, or an object met before
        return
    if not isinstance(a, int | float | str | bool | type(None) | np.generic):
        seen.add(id(a))
    assert type(a) is type(b), path
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        assert a.tobytes() == b.tobytes(), path
    elif isinstance(a, float | np.floating):
        assert struct.pack("<d", float(a)) == struct.pack("<d", float(b)) or (
            math.isnan(a) and math.isnan(b)
        ), path
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{k}]", seen)
    elif isinstance(a, dict):
        assert list(a) == list(b), path
        for k in a:
            assert_same(a[k], b[k], f"{path}[{k!r}]", seen)
    elif isinstance(a, Simulation):
        sa, sb = a.state_arrays(), b.state_arrays()
        assert_same(sa, sb, f"{path}.state_arrays()", seen)
    elif hasattr(a, "__dict__") and type(a).__module__.startswith(("granflow", "test")):
        # scratch space comes back empty (checkpoint.TRANSIENT): everything else is the same
        assert all(getattr(b, k) is None for k in checkpoint.TRANSIENT if hasattr(a, k)), path
        keep = [k for k in vars(a) if k not in checkpoint.TRANSIENT]
        assert_same({k: vars(a)[k] for k in keep}, {k: vars(b)[k] for k in keep}, path, seen)
    else:
        assert a == b, path


# ============================================================== the format


def test_a_checkpoint_is_an_inspectable_zip_of_json_and_npy(couette_file):
    exp, path = couette_file
    with zipfile.ZipFile(path) as zf:
        assert zf.testzip() is None
        names = set(zf.namelist())
        assert {"header.json", "tree.json", "sim/kin.npy", "sim/link.npy"} <= names
        assert not any(n.endswith((".pkl", ".pickle")) for n in names)
        header = json.loads(zf.read("header.json"))
    assert header["format"] == "granflow-checkpoint"
    assert header["format_version"] == checkpoint.FORMAT_VERSION
    assert header["granflow_version"] == granflow.__version__
    assert header["experiment"] == "granflow.flows.couette.CouetteRun"
    assert header["collisions_per_particle"] == exp.cpp
    assert header["phase"] == "average"
    assert load_config(__import__("tomllib").loads(header["config"])) == exp.config
    assert set(header["members"]) == names - {"header.json"}
    # the arrays open with numpy alone, without pickle; they are the experiment's own
    with np.load(path, allow_pickle=False) as data:
        np.testing.assert_array_equal(data["arrays/profiles._sums"], exp.profiles._sums)
        np.testing.assert_array_equal(data["sim/kin"], exp.sim.state[0])
    assert checkpoint.read_header(path) == header


def test_round_trip_is_exact(tmp_path):
    exp = partly_run(COUETTE, 10.0)
    path = tmp_path / "c.gfc"
    exp.save_checkpoint(path)
    back = load_checkpoint(path)
    assert_same(exp, back)
    assert back.config == exp.config
    assert back.sim.now == exp.sim.now
    # it continues exactly as the original does
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exp.run()
        back.run()
    xr.testing.assert_identical(exp.results(), back.results())
    assert_same(exp.sim, back.sim)


class Gadget:
    """A class of this test module, allowed in checkpoints by register()."""


checkpoint.register(Gadget)


def test_the_tree_is_generic_and_exact(tmp_path):
    exp = partly_run(BOX, 4.0)
    shared = np.arange(6.0).reshape(2, 3)
    gadget = Gadget()
    gadget.owner = exp  # a cycle back to the experiment
    gadget.values = [1, 2.5]
    exp.odd = {
        "floats": [math.inf, -math.inf, math.nan, -0.0, 1e-320, 1e308, 0.1, 5e-324],
        "ints": [0, -1, 2**63 - 1, -(2**63), 2**100],
        "numpy": [np.int64(2**62 + 1), np.uint64(2**64 - 1), np.int32(-7), np.float32(0.1),
                  np.float64(math.nan), np.float64(-math.inf), np.bool_(True), np.float16(3.5),
                  np.complex128(1 - 2j), np.longdouble(1) / 3],
        "strings": ["", "$tag", "ünïcode", "a\nb"],
        "tuples": (1, (2.0, None), ()),
        "nested": {"$not_a_tag": 1, 3: "int key", (1, 2): "tuple key", None: [], 2.5: True},
        "arrays": [shared, shared, np.zeros((0, 3)), np.asfortranarray(np.ones((3, 2))),
                   np.array(7, dtype=np.int16), np.array(["ab", "c"]), np.array([1 + 1j]),
                   np.array([True, False])],
        "gadgets": [gadget, gadget],
        "none": None,
    }  # fmt: skip
    exp.save_checkpoint(tmp_path / "c.gfc")
    back = load_checkpoint(tmp_path / "c.gfc")
    assert_same(exp.odd, back.odd, "odd")
    # shared objects come back shared, cycles closed
    arrays, gadgets = back.odd["arrays"], back.odd["gadgets"]
    assert arrays[0] is arrays[1]
    assert gadgets[0] is gadgets[1] and gadgets[0].owner is back
    assert back.odd["arrays"][3].flags.f_contiguous
    assert isinstance(back.odd["tuples"], tuple) and isinstance(back.odd["tuples"][1], tuple)
    assert type(back.odd["numpy"][0]) is np.int64 and back.odd["numpy"][0] == 2**62 + 1
    assert back.odd["numpy"][9] == np.longdouble(1) / 3


@pytest.mark.parametrize(
    ("value", "where"),
    [
        ({"a": [1, object()]}, "BoxRun.extra.a[1]"),
        ({1, 2}, "BoxRun.extra"),
        (lambda: 0, "BoxRun.extra"),
        (np.array([object()]), "BoxRun.extra"),
        ([np.ma.masked_array([1.0])], "BoxRun.extra[0]"),
        ({"when": __import__("datetime").date(2024, 1, 1)}, "BoxRun.extra.when"),
        (__import__("collections").OrderedDict(a=1), "BoxRun.extra"),
    ],
    ids=["object", "set", "function", "object-array", "masked", "date", "ordered-dict"],
)
def test_an_attribute_a_checkpoint_cannot_hold_is_named_when_saving(tmp_path, value, where):
    exp = make_run(load_config(BOX))
    exp.extra = value
    with pytest.raises(GranflowError) as info:
        exp.save_checkpoint(tmp_path / "c.gfc")
    message = str(info.value)
    assert message.startswith(f"cannot checkpoint {where}:"), message
    assert "\n" not in message
    assert not (tmp_path / "c.gfc").exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left either


def test_arrays_sharing_memory_are_refused_not_unlinked(tmp_path):
    exp = make_run(load_config(BOX))
    exp.acc_now = exp.sim.acc  # the simulation's own array: it would come back a copy
    with pytest.raises(GranflowError, match=r"BoxRun\.acc_now: an array sharing memory with "):
        exp.save_checkpoint(tmp_path / "c.gfc")
    del exp.acc_now
    exp.block = np.zeros(10)
    exp.part = exp.block[2:5]  # a view of another attribute
    with pytest.raises(GranflowError, match="sharing memory"):
        exp.save_checkpoint(tmp_path / "c.gfc")
    exp.part = exp.block[2:5].copy()
    exp.save_checkpoint(tmp_path / "c.gfc")


def test_a_simulation_attribute_the_state_does_not_save_is_named(tmp_path):
    exp = make_run(load_config(BOX))
    exp.sim.time_samples = np.zeros(3)
    with pytest.raises(GranflowError, match=r"BoxRun\.sim\.time_samples: an attribute that "):
        exp.save_checkpoint(tmp_path / "c.gfc")


def test_every_experiment_and_measurement_round_trips(tmp_path):
    for data in (BOX, COUETTE):
        exp = partly_run(data, 7.0)
        exp.save_checkpoint(tmp_path / "c.gfc")
        assert_same(exp, load_checkpoint(tmp_path / "c.gfc"))
    assert isinstance(exp, CouetteRun) and not isinstance(exp, BoxRun)


# ============================================================== refusals


def rewrite(src, dst, change):
    """Copy the checkpoint ``src`` to ``dst`` with ``change(members)`` applied to its members
    (a dict name -> bytes); the copy is a well-formed zip with correct CRCs."""
    with zipfile.ZipFile(src) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
        comment = zf.comment
    change(members)
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
        zf.comment = comment
    return dst


def edit_header(**fields):
    def change(members):
        header = json.loads(members["header.json"])
        header.update(fields)
        members["header.json"] = json.dumps(header).encode()

    return change


def data_offset(path, name):
    """Where the stored bytes of member ``name`` begin in the file."""
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(name)
    with open(path, "rb") as fh:
        fh.seek(info.header_offset + 26)
        n, m = struct.unpack("<HH", fh.read(4))
    return info.header_offset + 30 + n + m, info.file_size


def flipped(src, dst, offset):
    data = bytearray(src.read_bytes())
    data[offset] ^= 0x10
    dst.write_bytes(bytes(data))
    return dst


def refusal(path):
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: "), message
    return message


def test_cut_short_is_refused(couette_file, tmp_path):
    _, path = couette_file
    data = path.read_bytes()
    for keep in (0, 3, 100, len(data) // 3, len(data) // 2, len(data) - 30, len(data) - 1):
        cut = tmp_path / f"cut{keep}.gfc"
        cut.write_bytes(data[:keep])
        message = refusal(cut)
        assert "cut short" in message or "not a granflow checkpoint" in message, message


@pytest.mark.parametrize("member", ["sim/kin.npy", "sim/link.npy", "tree.json",
                                    "arrays/profiles._sums.npy", "header.json"])  # fmt: skip
def test_a_flipped_bit_is_refused(couette_file, tmp_path, member):
    _, path = couette_file
    start, size = data_offset(path, member)
    for where in (0.1, 0.5, 0.95):  # in the .npy header and in the data
        message = refusal(flipped(path, tmp_path / "bad.gfc", start + int(where * size)))
        assert "corrupt" in message, message


def test_a_flipped_byte_anywhere_is_refused_or_harmless(couette_file, tmp_path):
    # bytes outside the members' data (zip headers' dates, say) may change nothing: the file
    # then loads to the same experiment; nothing else may load
    exp, path = couette_file
    size = path.stat().st_size
    rng = random.Random(7)
    refused = 0
    for offset in sorted(rng.sample(range(size), 60)):
        bad = flipped(path, tmp_path / "bad.gfc", offset)
        try:
            back = load_checkpoint(bad)
        except CheckpointError as err:
            assert "\n" not in str(err)
            refused += 1
        else:
            assert_same(exp, back)
    assert refused >= 50  # nearly every byte is data


def test_checksums_and_sizes_are_checked(couette_file, tmp_path):
    _, path = couette_file
    header = checkpoint.read_header(path)
    members = dict(header["members"])
    members["sim/kin.npy"] = {**members["sim/kin.npy"], "sha256": "0" * 64}
    message = refusal(rewrite(path, tmp_path / "a.gfc", edit_header(members=members)))
    assert "sim/kin.npy is corrupt" in message
    members = dict(header["members"])
    members["tree.json"] = {**members["tree.json"], "bytes": 5}
    assert "tree.json holds" in refusal(rewrite(path, tmp_path / "b.gfc",
                                                edit_header(members=members)))  # fmt: skip
    # a member missing, or one the header does not list
    refusal(rewrite(path, tmp_path / "c.gfc", lambda m: m.pop("sim/ids.npy")))
    refusal(rewrite(path, tmp_path / "d.gfc", lambda m: m.update({"extra.npy": b"x"})))


def test_another_format_version_is_refused(couette_file, tmp_path):
    _, path = couette_file
    for version in (checkpoint.FORMAT_VERSION + 1, 0, "1", None):
        bad = rewrite(path, tmp_path / "v.gfc", edit_header(format_version=version))
        message = refusal(bad)
        assert "checkpoint format version" in message and "start the run afresh" in message


def test_another_granflow_version_is_refused(couette_file, tmp_path):
    _, path = couette_file
    bad = rewrite(path, tmp_path / "v.gfc", edit_header(granflow_version="0.0.1"))
    message = refusal(bad)
    assert "written by granflow 0.0.1" in message and granflow.__version__ in message


def test_other_sources_of_this_version_load_with_a_warning(couette_file, tmp_path):
    exp, path = couette_file
    other = rewrite(path, tmp_path / "s.gfc", edit_header(sources="0123456789abcdef"))
    with pytest.warns(checkpoint.CheckpointWarning, match="other sources"):
        back = load_checkpoint(other)
    assert_same(exp, back)


def test_a_pickle_is_never_unpickled(tmp_path):
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):  # unpickling this would create the marker file
            return (open, (str(marker), "w"))

    bad = tmp_path / "checkpoint.pkl"
    bad.write_bytes(pickle.dumps(Payload(), protocol=pickle.HIGHEST_PROTOCOL))
    message = refusal(bad)
    assert "is a pickle" in message and "no longer read" in message
    assert not marker.exists()


def test_foreign_files_are_refused(tmp_path):
    npz = tmp_path / "foreign.npz"
    np.savez(npz, x=np.arange(3))
    assert "not a granflow checkpoint" in refusal(npz)
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as zf:
        zf.writestr("header.json", "{}")
    assert "not a granflow checkpoint" in refusal(other)
    noise = tmp_path / "noise.gfc"
    noise.write_bytes(random.Random(1).randbytes(5000))
    assert "not a granflow checkpoint" in refusal(noise)
    empty = tmp_path / "empty.gfc"
    empty.write_bytes(b"")
    refusal(empty)
    refusal(tmp_path)  # a directory
    assert "no such checkpoint" in refusal(tmp_path / "missing.gfc")


def test_a_class_outside_the_allowlist_is_refused_without_importing_it(couette_file, tmp_path):
    _, path = couette_file

    def change(members):
        tree = json.loads(members["tree.json"])
        tree["state"]["profiles"]["$object"] = "subprocess.Popen"
        members["tree.json"] = json.dumps(tree).encode()
        header = json.loads(members["header.json"])
        header["members"]["tree.json"] = {
            "bytes": len(members["tree.json"]),
            "sha256": hashlib.sha256(members["tree.json"]).hexdigest(),
        }
        members["header.json"] = json.dumps(header).encode()

    message = refusal(rewrite(path, tmp_path / "evil.gfc", change))
    assert "may not hold: subprocess.Popen" in message


def test_an_overlapping_state_is_refused(couette_file, tmp_path):
    _, path = couette_file

    def change(members):
        kin = np.load(io.BytesIO(members["sim/kin.npy"]))
        kin[1, :] = kin[0, :]  # disk 1 on top of disk 0
        buf = io.BytesIO()
        np.save(buf, kin)
        members["sim/kin.npy"] = buf.getvalue()
        header = json.loads(members["header.json"])
        header["members"]["sim/kin.npy"].update(
            bytes=len(buf.getvalue()), sha256=hashlib.sha256(buf.getvalue()).hexdigest()
        )
        members["header.json"] = json.dumps(header).encode()

    message = refusal(rewrite(path, tmp_path / "overlap.gfc", change))
    assert "overlap" in message


# ============================================================== through the command line


def test_the_cli_refuses_a_bad_checkpoint_with_one_line_and_exit_code_2(couette_file, tmp_path):
    _, path = couette_file
    config = tmp_path / "c.toml"
    config.write_text(tomli_w.dumps(COUETTE))
    start, size = data_offset(path, "sim/kin.npy")
    cases = {
        "flipped": lambda p: flipped(path, p, start + size // 2),
        "cut": lambda p: p.write_bytes(path.read_bytes()[: size // 2]),
        "pickle": lambda p: p.write_bytes(pickle.dumps({"a": 1})),
        "version": lambda p: rewrite(path, p, edit_header(format_version=99)),
    }
    for name, make in cases.items():
        out = tmp_path / name
        out.mkdir()
        make(out / "checkpoint.gfc")
        result = CliRunner().invoke(app, ["run", str(config), "-o", str(out), "--resume",
                                          "--no-progress"])  # fmt: skip
        assert result.exit_code == 2, (name, result.output)
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in result.output, (name, result.output)
        assert "checkpoint.gfc" in lines[0], (name, lines[0])
        assert not (out / "results.nc").exists()


def test_resume_with_only_an_old_pickle_checkpoint_says_the_format_changed(tmp_path):
    config = tmp_path / "c.toml"
    config.write_text(tomli_w.dumps(COUETTE))
    (tmp_path / "checkpoint.pkl").write_bytes(pickle.dumps({"a": 1}))
    result = CliRunner().invoke(app, ["run", str(config), "-o", str(tmp_path), "--resume"])
    assert result.exit_code == 2
    text = result.output.strip()
    assert len(text.splitlines()) == 1
    assert "checkpoint.pkl" in text and "format changed" in text


@pytest.mark.parametrize(("output", "saves"), [
    ({}, 1),  # 60 s of wall time by default: a short run saves once, at its end
    ({"checkpoint_seconds": 1e-9}, "many"),  # at every stop of the run's loop
    ({"checkpoint_every": 10.0}, 3),  # 10 and 20 collisions per particle, then the end
])  # fmt: skip
def test_checkpoints_by_wall_clock_unless_counted_in_collisions(tmp_path, monkeypatch, output,
                                                                saves):  # fmt: skip
    from granflow.runner import run_config

    written = []
    original = CouetteRun.save_checkpoint

    def counting(self, path):
        written.append(self.cpp)
        original(self, path)

    monkeypatch.setattr(CouetteRun, "save_checkpoint", counting)
    stops = []  # the run's stops: where its callback is called
    original_run = CouetteRun.run

    def run(self, callback=None, **kwargs):
        def counted(experiment):
            stops.append(experiment.cpp)
            callback(experiment)

        return original_run(self, callback=counted, **kwargs)

    monkeypatch.setattr(CouetteRun, "run", run)
    data = {**COUETTE, "output": {**COUETTE["output"], **output},
            "run": {**COUETTE["run"], "settle": 15, "average": 10, "settle_strain": 0,
                    "average_strain": 0}}  # fmt: skip
    if "checkpoint_every" not in output:
        data["output"].pop("checkpoint_every", None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_config(load_config(data), tmp_path / "out", log=lambda m: None)
    if saves == "many":  # one at every stop, and the last at the end
        assert len(written) == len(stops) + 1 > 3
    else:
        assert len(written) == saves
    assert load_checkpoint(tmp_path / "out" / "checkpoint.gfc").cpp == written[-1]
