"""Checkpoints: a whole experiment in one portable file that loading checks before trusting.

A checkpoint (``DIR/checkpoint.gfc`` from ``granflow run``) is an uncompressed zip archive
(ZIP64), so one ``os.replace`` puts it in place atomically and any zip tool, or
``numpy.load``, opens it; no member is a pickle, so reading one runs no code from the file:

* ``header.json``: ``format`` (``"granflow-checkpoint"``), ``format_version``, the
  ``granflow_version`` and ``sources`` (a digest of the package's sources) that wrote it, the
  ``experiment`` class, the resolved ``config`` as TOML, where the run stood
  (``collisions_per_particle``, ``time``, ``phase``), and ``members``: each payload member's
  size and SHA-256 (and an array's dtype and shape);
* ``tree.json``: the experiment's attributes, walked generically (:func:`save`);
* ``sim/*.npy``: the engine state, the arrays :meth:`granflow.simulation.Simulation.state_arrays`
  gives (the same as ``state.npz``);
* ``arrays/*.npy``: every other numpy array of the experiment, named by its attribute path.

The tree holds what JSON holds (None, bool, int, str, finite floats exactly, by their shortest
repr) and tagged nodes for the rest: non-finite floats, numpy scalars (with their dtype),
tuples, dicts with keys other than strings, arrays, the config (re-validated from the header),
config sections (re-validated), the simulation (rebuilt and checked from its arrays), and
objects of the classes in :data:`ALLOWED` (or :func:`register`-ed): rebuilt as
``cls.__new__(cls)`` with their attribute dict, no constructor run. An object seen twice is
stored once and comes back shared. Anything else is refused when the checkpoint is written,
naming its attribute path, so a new kind of attribute shows up in the tests that save one.

Loading refuses, with one line naming the file and the reason (:class:`CheckpointError`): a
file that is not a zip archive (an old pickle checkpoint is named as such and never
unpickled), a zip that is not a granflow checkpoint, a file cut short, a member whose size or
checksum differs from the header's (the header itself is covered by the zip's CRC-32), another
format version, another granflow version (a checkpoint carries the experiment's own
attributes, which may change between versions, and a resumed run must be exact), a config that
this version does not accept, and a state that fails the simulation's own checks (shapes,
stored indices, overlapping disks). Written by other sources of the same version, a checkpoint
is read with a :class:`CheckpointWarning`.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import importlib
import json
import math
import re
import tomllib
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

import granflow
from granflow.errors import CheckpointError, GranflowError
from granflow.io import atomic_path

__all__ = [
    "ALLOWED",
    "FORMAT",
    "FORMAT_VERSION",
    "CheckpointWarning",
    "load",
    "read_header",
    "register",
    "save",
    "source_digest",
]

FORMAT = "granflow-checkpoint"
FORMAT_VERSION = 1
MAGIC = b"granflow checkpoint"  # the zip archive's comment
HEADER = "header.json"
TREE = "tree.json"
MAX_HEADER_BYTES = 1 << 26  # a header is a few kB: anything near this is not one

#: attributes of the allowed classes that are scratch space, stored as None
TRANSIENT = frozenset({"_scratch"})
#: The classes whose objects a checkpoint may hold (besides the experiments of
#: :data:`granflow.flows.FLOWS`, which are allowed as they are listed there), by qualified
#: name: loading imports nothing and builds nothing that is not named here.
ALLOWED = frozenset({
    "granflow.flows.box.BoxRun",
    "granflow.flows.couette.CouetteRun",
    "granflow.flows.convergence.DriftTest",
    "granflow.flows.convergence.History",
    "granflow.flows.schedule.RateMeter",
    "granflow.flows.schedule.TimeGrid",
    "granflow.flows.window.AveragingWindow",
    "granflow.flows.window.Layout",
    "granflow.measure.blocking.TimeSeries",
    "granflow.measure.distributions.CollisionAngleHistogram",
    "granflow.measure.distributions.VelocityDistribution",
    "granflow.measure.paircorr.PairCorrelation",
    "granflow.measure.paircorr.RadialDistribution",
    "granflow.measure.strips.StripProfiles",
    "granflow.measure.strips.StripSnapshot",
})  # fmt: skip
_REGISTERED: dict[str, type] = {}

_PICKLE_START = b"\x80"  # protocol 2 and later
_ZIP_START = b"PK\x03\x04"
_TAG = "$"


class CheckpointWarning(UserWarning):
    """A checkpoint written by other sources of this granflow version."""


def register(cls: type) -> type:
    """Allow objects of ``cls`` in checkpoints (usable as a class decorator)."""
    _REGISTERED[_qualname(cls)] = cls
    return cls


def _qualname(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _allowed_names() -> set[str]:
    from granflow.flows import FLOWS

    return {*ALLOWED, *(f"{module}.{name}" for module, name, _ in FLOWS.values()), *_REGISTERED}


def _resolve_class(name: str) -> type:
    """The class an allowed qualified name stands for (the only import a load makes)."""
    if name in _REGISTERED:
        return _REGISTERED[name]
    if name not in _allowed_names():
        raise ValueError(f"it names a class that checkpoints may not hold: {name}")
    module, _, qual = name.rpartition(".")
    return getattr(importlib.import_module(module), qual)


def _section_classes() -> dict[str, type]:
    """The config models a checkpoint may hold (re-validated when read), by qualified name."""
    from granflow.config import CELL_MODELS, SECTIONS, Config

    return {_qualname(c): c for c in (Config, *SECTIONS.values(), *CELL_MODELS.values())}


_SOURCES: str | None = None


def source_digest() -> str:
    """SHA-256 (16 hex digits) of every source file of the installed package."""
    global _SOURCES
    if _SOURCES is None:
        root = Path(granflow.__file__).resolve().parent
        digest = hashlib.sha256()
        for path in sorted(root.rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode() + b"\0")
            digest.update(path.read_bytes())
        _SOURCES = digest.hexdigest()[:16]
    return _SOURCES


# --------------------------------------------------------------------------------------------
# writing


class _Unsupported(GranflowError, TypeError):
    """An attribute a checkpoint cannot hold (raised when saving)."""


class _Encoder:
    """Walks an experiment into a JSON tree and a list of arrays to store."""

    def __init__(self, config):
        self.config = config
        self.arrays: dict[str, np.ndarray] = {}  # member name -> array
        self.array_names: dict[int, str] = {}  # id(array) -> member name
        self.paths: dict[str, str] = {}  # member name -> attribute path
        self.object_ids: dict[int, int] = {}  # id(object) -> its number in the tree
        self.keep: list[Any] = []  # objects whose id() is in use, alive till the end
        self.allowed = _allowed_names()
        self.simulations = 0

    def fail(self, path: str, value: Any, why: str = "") -> None:
        kind = type(value)
        raise _Unsupported(
            f"cannot checkpoint {path}: {why or 'a ' + _qualname(kind)} (a checkpoint holds "
            "None, bool, int, float, str, lists, tuples, dicts, numpy arrays and scalars, the "
            "config and objects of the classes in granflow.checkpoint.ALLOWED)"
        )

    def member(self, path: str, prefix: str) -> str:
        if prefix == "arrays":  # the path without the experiment's class name
            path = path.partition(".")[2] or path
        stem = re.sub(r"[^A-Za-z0-9_.-]", "_", path).strip(".") or "value"
        name = f"{prefix}/{stem}.npy"
        k = 2
        while name in self.arrays:
            name = f"{prefix}/{stem}~{k}.npy"
            k += 1
        return name

    def check_views(self) -> None:
        """Refuse arrays that share memory with one another (a view, or the simulation's own
        array kept by the experiment): stored apart, they would come back unlinked."""
        items = list(self.arrays.items())
        for k, (name_a, a) in enumerate(items):
            for name_b, b in items[k + 1 :]:
                if name_a.startswith("sim") and name_b.startswith("sim"):
                    continue  # the engine's records share one block: Simulation restores it
                if np.may_share_memory(a, b):
                    path = name_b if name_a.startswith("sim") else name_a
                    self.fail(self.paths.get(path, path), a,
                              f"an array sharing memory with {self.paths.get(name_b, name_b)}; "
                              "keep a copy")  # fmt: skip

    def array(self, value: np.ndarray, path: str, prefix: str = "arrays") -> str:
        if value.dtype.hasobject:
            self.fail(path, value, "an array of Python objects")
        name = self.array_names.get(id(value))
        if name is None:
            name = self.member(path, prefix)
            self.arrays[name] = value
            self.paths[name] = path if prefix == "arrays" else f"Simulation.{path}"
            if prefix == "arrays":  # the simulation's arrays are its own, never shared
                self.array_names[id(value)] = name
            self.keep.append(value)
        return name

    def encode(self, value: Any, path: str) -> Any:
        kind = type(value)
        if value is None or kind is bool or kind is int or kind is str:
            return value
        if kind is float:
            return value if math.isfinite(value) else {"$float": repr(value)}
        if isinstance(value, np.generic):
            return self.scalar(value, path)
        if kind is np.ndarray:
            return {"$array": self.array(value, path)}
        if kind is list:
            return [self.encode(v, f"{path}[{k}]") for k, v in enumerate(value)]
        if kind is tuple:
            return {"$tuple": [self.encode(v, f"{path}[{k}]") for k, v in enumerate(value)]}
        if kind is dict:
            if all(type(k) is str and not k.startswith(_TAG) for k in value):
                return {k: self.encode(v, f"{path}.{k}") for k, v in value.items()}
            pairs = [[self.encode(k, f"{path}<key {k!r}>"), self.encode(v, f"{path}[{k!r}]")]
                     for k, v in value.items()]  # fmt: skip
            return {"$dict": pairs}
        return self.instance(value, path)

    def scalar(self, value: np.generic, path: str) -> Any:
        dtype = value.dtype
        if dtype.kind == "b":
            return {"$scalar": dtype.str, "value": bool(value)}
        if dtype.kind in "iu":
            return {"$scalar": dtype.str, "value": int(value)}
        if dtype.kind == "f" and dtype.itemsize <= 8:  # float() is exact for these
            return {"$scalar": dtype.str, "value": self.encode(float(value), path)}
        return {"$scalar0d": self.array(np.asarray(value), path)}

    def instance(self, value: Any, path: str) -> Any:
        from granflow.sections import _Section
        from granflow.simulation import (
            CLOCK_ATTRIBUTES,
            DERIVED_ATTRIBUTES,
            SAVED_ATTRIBUTES,
            Simulation,
        )

        if id(value) in self.object_ids:
            return {"$ref": self.object_ids[id(value)]}
        number = len(self.object_ids)
        kind = type(value)
        if value is self.config:
            node = {"$config": number}
        elif isinstance(value, _Section):
            if _qualname(kind) not in _section_classes():
                self.fail(path, value)
            node = {"$section": _qualname(kind), "id": number,
                    "data": self.encode(value.model_dump(mode="python"), path)}  # fmt: skip
        elif kind is Simulation:
            unknown = set(vars(value)) - SAVED_ATTRIBUTES - CLOCK_ATTRIBUTES - DERIVED_ATTRIBUTES
            if unknown:
                self.fail(f"{path}.{sorted(unknown)[0]}", value,
                          "an attribute that Simulation.state_arrays does not save")  # fmt: skip
            prefix = "sim" if self.simulations == 0 else f"sim{self.simulations + 1}"
            self.simulations += 1
            names = {key: self.array(np.asarray(a), key, prefix)
                     for key, a in value.state_arrays().items()}  # fmt: skip
            node = {"$simulation": names, "id": number,
                    "clock": {k: self.encode(getattr(value, k), f"{path}.{k}")
                              for k in sorted(CLOCK_ATTRIBUTES) if hasattr(value, k)}}  # fmt: skip
        elif _qualname(kind) in self.allowed:
            state = getattr(value, "__dict__", None)
            if state is None:
                self.fail(path, value, f"a {_qualname(kind)} without an attribute dict")
            self.object_ids[id(value)] = number
            self.keep.append(value)
            # scratch space (buffers a measurement keeps between samples) holds no result:
            # it is stored empty and grown again at the next sample
            state = {k: (None if k in TRANSIENT else v) for k, v in state.items()}
            return {"$object": _qualname(kind), "id": number,
                    "state": self.encode(state, path)}  # fmt: skip
        else:
            self.fail(path, value)
        self.object_ids[id(value)] = number
        self.keep.append(value)
        return node


class _HashingWriter:
    """A write-only file that passes bytes on and counts and hashes them."""

    def __init__(self, raw):
        self.raw = raw
        self.sha = hashlib.sha256()
        self.size = 0

    def write(self, data) -> int:
        data = memoryview(data).cast("B")
        self.sha.update(data)
        self.size += len(data)
        return self.raw.write(data)

    def flush(self) -> None:
        self.raw.flush()


def save(experiment, path) -> None:
    """Write ``experiment`` (an :class:`granflow.flows.base.Experiment`) to ``path``
    atomically. Raises a :class:`granflow.errors.GranflowError` naming the attribute path of
    anything a checkpoint cannot hold, before anything is written."""
    config = experiment.config
    encoder = _Encoder(config)
    name = _qualname(type(experiment))
    if name not in encoder.allowed:
        encoder.fail(type(experiment).__name__, experiment)
    tree = encoder.encode(experiment, type(experiment).__name__)
    encoder.check_views()
    tree_bytes = json.dumps(tree, allow_nan=False, separators=(",", ":")).encode()
    members: dict[str, dict[str, Any]] = {}
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
            with zf.open(TREE, "w", force_zip64=True) as raw:
                out = _HashingWriter(raw)
                out.write(tree_bytes)
            members[TREE] = {"bytes": out.size, "sha256": out.sha.hexdigest()}
            for member, arr in encoder.arrays.items():
                with zf.open(member, "w", force_zip64=True) as raw:
                    out = _HashingWriter(raw)
                    np.lib.format.write_array(out, np.asarray(arr), allow_pickle=False)
                members[member] = {"bytes": out.size, "sha256": out.sha.hexdigest(),
                                   "dtype": arr.dtype.str, "shape": list(arr.shape)}  # fmt: skip
            sim = getattr(experiment, "sim", None)
            header = {
                "format": FORMAT,
                "format_version": FORMAT_VERSION,
                "granflow_version": granflow.__version__,
                "sources": source_digest(),
                "written": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                "experiment": name,
                "collisions_per_particle": float(experiment.cpp),
                "time": float(sim.now) if sim is not None else None,
                "phase": getattr(experiment, "phase", None),
                "config": config.to_toml(),
                "members": members,
            }
            zf.writestr(HEADER, json.dumps(header, indent=1, allow_nan=False))
            zf.comment = MAGIC


# --------------------------------------------------------------------------------------------
# reading


class _HashingReader:
    """A read-only file that hashes what is read through it."""

    def __init__(self, raw):
        self.raw = raw
        self.sha = hashlib.sha256()
        self.size = 0

    def read(self, n: int = -1) -> bytes:
        data = self.raw.read(n)
        self.sha.update(data)
        self.size += len(data)
        return data

    def readinto(self, buffer) -> int:
        view = memoryview(buffer).cast("B")
        got = 0
        while got < len(view):
            chunk = self.read(min(len(view) - got, 1 << 22))
            if not chunk:
                break
            view[got : got + len(chunk)] = chunk
            got += len(chunk)
        return got


class _Reader:
    """The members of an open checkpoint, each checked against the header when read."""

    def __init__(self, zf: zipfile.ZipFile, members: dict[str, Any]):
        self.zf = zf
        self.members = members
        self.arrays: dict[str, np.ndarray] = {}
        self.objects: dict[int, Any] = {}

    def raw(self, name: str) -> tuple[_HashingReader, Any]:
        entry = self.members.get(name)
        if not isinstance(entry, dict):
            raise ValueError(f"the header lists no member {name}")
        info = self.zf.getinfo(name)
        if info.file_size != entry.get("bytes"):
            raise ValueError(f"{name} holds {info.file_size} bytes, the header says "
                             f"{entry.get('bytes')}")  # fmt: skip
        return _HashingReader(self.zf.open(info)), entry

    def finish(self, name, reader: _HashingReader, entry) -> None:
        if reader.read(1):  # also makes the zip check the member's CRC-32
            raise ValueError(f"{name} is longer than its contents")
        if reader.sha.hexdigest() != entry.get("sha256"):
            raise ValueError(f"{name} is corrupt (its SHA-256 differs from the header's)")

    def bytes(self, name: str) -> bytes:
        reader, entry = self.raw(name)
        data = reader.read()
        self.finish(name, reader, entry)
        return data

    def array(self, name: Any) -> np.ndarray:
        if not isinstance(name, str):
            raise ValueError(f"an array reference is not a member name: {name!r}")
        if name in self.arrays:
            return self.arrays[name]
        reader, entry = self.raw(name)
        version = np.lib.format.read_magic(reader)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(reader)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(reader)
        else:
            raise ValueError(f"{name} is an .npy of unknown version {version}")
        if dtype.hasobject:
            raise ValueError(f"{name} is an array of Python objects")
        if dtype.str != entry.get("dtype") or list(shape) != entry.get("shape"):
            raise ValueError(f"{name} is a {dtype.str} array of shape {shape}, the header says "
                             f"{entry.get('dtype')} of shape {entry.get('shape')}")  # fmt: skip
        arr = np.empty(shape, dtype=dtype, order="F" if fortran else "C")
        if reader.readinto(arr.reshape(-1, order="A").view(np.uint8)) != arr.nbytes:
            raise ValueError(f"{name} is cut short")
        self.finish(name, reader, entry)
        self.arrays[name] = arr
        return arr


def _tag(node: dict) -> str | None:
    tags = [k for k in node if k.startswith(_TAG)]
    return tags[0] if len(tags) == 1 else None


class _Decoder:
    def __init__(self, reader: _Reader, config, path):
        self.reader = reader
        self.config = config
        self.path = path
        self.objects: dict[int, Any] = {}

    def decode(self, node: Any) -> Any:
        if node is None or isinstance(node, bool | int | float | str):
            return node
        if isinstance(node, list):
            return [self.decode(v) for v in node]
        if not isinstance(node, dict):
            raise ValueError(f"the tree holds a {type(node).__name__}")
        tag = _tag(node)
        if tag is None:
            if any(k.startswith(_TAG) for k in node):
                raise ValueError(f"the tree holds an unknown node {sorted(node)}")
            return {k: self.decode(v) for k, v in node.items()}
        method = getattr(self, "_" + tag[1:], None)
        if method is None:
            raise ValueError(f"the tree holds an unknown node {tag}")
        return method(node)

    def _float(self, node):
        text = node["$float"]
        if text not in ("inf", "-inf", "nan"):
            raise ValueError(f"{text!r} is not a non-finite float")
        return float(text)

    def _scalar(self, node):
        dtype = np.dtype(node["$scalar"])
        if dtype.kind not in "biuf" or dtype.hasobject:
            raise ValueError(f"a scalar of dtype {dtype} is not stored this way")
        value = self.decode(node["value"])
        integral = dtype.kind in "biu"
        if not isinstance(value, bool | int | float) or (integral and isinstance(value, float)):
            raise ValueError(f"a {dtype} scalar holds {value!r}")
        out = dtype.type(value)
        if dtype.kind in "iu" and int(out) != value:
            raise ValueError(f"{value} does not fit a {dtype}")
        return out

    def _scalar0d(self, node):
        arr = self.reader.array(node["$scalar0d"])
        if arr.shape != ():
            raise ValueError("a stored scalar is not 0-dimensional")
        return arr[()]

    def _array(self, node):
        return self.reader.array(node["$array"])

    def _tuple(self, node):
        return tuple(self.decode(v) for v in node["$tuple"])

    def _dict(self, node):
        out = {}
        for pair in node["$dict"]:
            key, value = pair
            out[self.decode(key)] = self.decode(value)
        return out

    def _ref(self, node):
        return self.objects[node["$ref"]]

    def _config(self, node):
        self.objects[node["$config"]] = self.config
        return self.config

    def _section(self, node):
        cls = _section_classes().get(node["$section"])
        if cls is None:
            raise ValueError(f"{node['$section']!r} is not a config section")
        value = cls.model_validate(self.decode(node["data"]))
        self.objects[node["id"]] = value
        return value

    def _simulation(self, node):
        from granflow.simulation import CLOCK_ATTRIBUTES, Simulation

        names = node["$simulation"]
        if not isinstance(names, dict):
            raise ValueError("the simulation's arrays are not listed by name")
        arrays = {key: self.reader.array(name) for key, name in names.items()}
        sim = Simulation.from_state_arrays(arrays, self.path)
        for key, value in node.get("clock", {}).items():
            if key in CLOCK_ATTRIBUTES:
                setattr(sim, key, self.decode(value))
        self.objects[node["id"]] = sim
        return sim

    def _object(self, node):
        cls = _resolve_class(node["$object"])
        obj = cls.__new__(cls)
        self.objects[node["id"]] = obj  # before its state: an object may refer back to it
        state = self.decode(node["state"])
        if not isinstance(state, dict) or not all(isinstance(k, str) for k in state):
            raise ValueError(f"the attributes of a {node['$object']} are not a table")
        if dataclasses.is_dataclass(cls):
            names = {f.name for f in dataclasses.fields(cls)}
            if set(state) != names:
                raise ValueError(f"its {cls.__name__} has attributes {sorted(state)}, this "
                                 f"version's has {sorted(names)}")  # fmt: skip
        obj.__dict__.update(state)
        return obj


def _open(path: Path) -> zipfile.ZipFile:
    try:
        with open(path, "rb") as fh:
            start = fh.read(4)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: there is no such checkpoint") from None
    except IsADirectoryError:
        raise CheckpointError(f"{path}: is a directory, not a checkpoint") from None
    except OSError as err:
        raise CheckpointError(f"{path}: cannot be read ({err.strerror or err})") from None
    if start.startswith(_PICKLE_START):
        raise CheckpointError(
            f"{path}: is a pickle, the checkpoint format of earlier granflow versions, which "
            "is no longer read (unpickling runs code from the file); start the run afresh"
        )
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        why = ("cut short or corrupt (no zip directory at its end)" if start == _ZIP_START
               else "not a granflow checkpoint (not a zip archive)")  # fmt: skip
        raise CheckpointError(f"{path}: {why}") from err
    return zf


def _read_header(zf: zipfile.ZipFile, path: Path) -> dict[str, Any]:
    names = set(zf.namelist())
    if HEADER not in names or zf.comment != MAGIC:
        zf.close()
        raise CheckpointError(f"{path}: not a granflow checkpoint (a zip archive without a "
                              f"granflow {HEADER})")  # fmt: skip
    info = zf.getinfo(HEADER)
    if info.file_size > MAX_HEADER_BYTES:
        raise ValueError(f"{HEADER} is {info.file_size} bytes long")
    header = json.loads(zf.read(HEADER).decode("utf-8"))
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{HEADER} is not a granflow checkpoint header")
    return header


def _check_versions(header: dict[str, Any], path: Path) -> None:
    version = header.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {version!r}, this granflow reads version "
            f"{FORMAT_VERSION} only; start the run afresh"
        )
    written = header.get("granflow_version")
    if written != granflow.__version__:
        raise CheckpointError(
            f"{path}: written by granflow {written}, this is granflow {granflow.__version__} "
            "(a checkpoint holds the experiment's own attributes, which change between "
            "versions); continue it with the version that wrote it, or start afresh"
        )


def read_header(path) -> dict[str, Any]:
    """The header of the checkpoint at ``path`` (checked as :func:`load` checks it; the
    payload is not read)."""
    path = Path(path)
    zf = _open(path)
    try:
        with zf:
            header = _read_header(zf, path)
    except GranflowError:
        raise
    except Exception as err:  # a corrupt file can fail in any of the parsers: name it
        raise CheckpointError(f"{path}: corrupt ({_reason(err)})") from None
    _check_versions(header, path)
    return header


def _reason(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) < 300 else text[:297] + "..."


def load(path):
    """The experiment saved at ``path`` by :func:`save`, every member checked (see the module
    notes); raises :class:`granflow.errors.CheckpointError` with one line otherwise."""
    from granflow.config import load_config
    from granflow.errors import ConfigError, StateError
    from granflow.flows.base import Experiment

    path = Path(path)
    zf = _open(path)
    with zf:
        try:
            header = _read_header(zf, path)
        except GranflowError:
            raise
        except Exception as err:
            raise CheckpointError(f"{path}: corrupt ({_reason(err)})") from None
        _check_versions(header, path)
        try:
            config = load_config(tomllib.loads(header["config"]))
        except ConfigError as err:
            raise CheckpointError(f"{path}: its config is not valid here: {err}") from None
        except Exception as err:
            raise CheckpointError(f"{path}: corrupt (its config: {_reason(err)})") from None
        try:
            members = header["members"]
            if not isinstance(members, dict) or set(members) != set(zf.namelist()) - {HEADER}:
                raise ValueError("its members differ from those the header lists")
            reader = _Reader(zf, members)
            tree = json.loads(reader.bytes(TREE).decode("utf-8"))
            experiment = _Decoder(reader, config, path).decode(tree)
            for name in members:  # every checksum, also of members the tree does not use
                if name != TREE and name not in reader.arrays:
                    reader.array(name)
        except StateError as err:
            raise CheckpointError(str(err) if str(path) in str(err) else f"{path}: {err}") from None
        except (GranflowError, Exception) as err:
            raise CheckpointError(f"{path}: corrupt ({_reason(err)})") from None
    if not isinstance(experiment, Experiment) or _qualname(type(experiment)) != header.get(
        "experiment"
    ):
        raise CheckpointError(f"{path}: corrupt (it does not hold the {header.get('experiment')} "
                              "its header names)")  # fmt: skip
    if header.get("sources") != source_digest():
        warnings.warn(
            f"{path} was written by other sources of granflow {granflow.__version__} "
            f"({header.get('sources')}, these are {source_digest()}): the resumed run may "
            "differ from one never stopped",
            CheckpointWarning,
            stacklevel=2,
        )
    return experiment
