"""One room per flow: each kind of cell is a module that builds its Simulation from its config
section, drives its experiment (phases, control, convergence) and assembles its results.

* :mod:`granflow.flows.base`: what every flow shares (the settling and averaging phases, the
  schedule of stops, checkpoints);
* :mod:`granflow.flows.box`: the fully periodic box of homogeneous granular gas;
* :mod:`granflow.flows.couette`: the paper's Couette cell between two walls;
* :mod:`granflow.flows.chute`: gravity-driven flow down an incline, a floor and a free surface;
* :mod:`granflow.flows.shear`: uniform simple shear between Lees-Edwards images.

Each flow's ``[cell]`` settings sit beside it (``box_cell.py``, ``couette_cell.py``,
``chute_cell.py``, ``shear_cell.py``), light modules that :mod:`granflow.config` imports without
loading the engine. This package's own namespace stays light too: :func:`make_run` and
:func:`build_simulation` import a flow only when it is asked for.
"""

from __future__ import annotations

from importlib import import_module

from granflow.errors import GranflowError

__all__ = ["FLOWS", "MEASURE_BYTES_PER_DISK", "build_simulation", "make_run", "preflight"]

#: Memory the measurements take per disk while sampling (copies of positions and velocities,
#: strip weights), besides the engine state.
MEASURE_BYTES_PER_DISK = 256

#: ``cell.kind`` -> (module, experiment class, simulation builder)
FLOWS: dict[str, tuple[str, str, str]] = {
    "box": ("granflow.flows.box", "BoxRun", "box_simulation_from_config"),
    "couette": ("granflow.flows.couette", "CouetteRun", "couette_simulation"),
    "chute": ("granflow.flows.chute", "ChuteRun", "chute_simulation"),
    "shear": ("granflow.flows.shear", "ShearRun", "shear_simulation_from_config"),
}


def _flow(kind: str, what: int):
    try:
        entry = FLOWS[kind]
    except KeyError:
        raise GranflowError(f"cell.kind = {kind!r} cannot be run yet") from None
    return getattr(import_module(entry[0]), entry[what])


def make_run(config):
    """The experiment object for a validated config's cell kind."""
    return _flow(config.cell.kind, 1)(config)


def build_simulation(config):
    """The starting state a validated config describes (no experiment around it)."""
    return _flow(config.cell.kind, 2)(config)


def preflight(config, memory: int | None = None) -> int:
    """Refuse a system that cannot be built on this machine before any work starts: its engine
    state and measurements must fit in ``memory`` bytes (default: the machine's memory).
    Raises :class:`granflow.errors.ConfigError` naming ``cell.particles``; returns the bytes
    the run will need."""
    from granflow.errors import ConfigError
    from granflow.memory import physical_memory
    from granflow.simulation import Simulation

    n = config.cell.particles
    nx, ny = config.cell.cell_grid
    need = Simulation.estimate_bytes(n, int(nx * ny)) + MEASURE_BYTES_PER_DISK * n
    memory = physical_memory() if memory is None else memory
    if memory is not None and need > memory:
        raise ConfigError(
            f"cell.particles = {n} is out of range for this machine: {n} disks on a cell grid "
            f"of {nx:.0f} x {ny:.0f} need about {need / 1e9:.3g} GB, more than its "
            f"{memory / 1e9:.3g} GB of memory",
            key="cell.particles",
        )
    return need
