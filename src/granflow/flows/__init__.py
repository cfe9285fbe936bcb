"""One room per flow: each kind of cell is a module that builds its Simulation from its config
section, drives its experiment (phases, control, convergence) and assembles its results.

* :mod:`granflow.flows.base`: what every flow shares (the settling and averaging phases, the
  schedule of stops, checkpoints);
* :mod:`granflow.flows.box`: the fully periodic box of homogeneous granular gas;
* :mod:`granflow.flows.couette`: the paper's Couette cell between two walls;
* :mod:`granflow.flows.shear`: uniform simple shear between Lees-Edwards images.

Each flow's ``[cell]`` settings sit beside it (``box_cell.py``, ``couette_cell.py``,
``shear_cell.py``), light
modules that :mod:`granflow.config` imports without loading the engine. This package's own
namespace stays light too: :func:`make_run` and :func:`build_simulation` import a flow only
when it is asked for.
"""

from __future__ import annotations

from importlib import import_module

from granflow.errors import GranflowError

__all__ = ["FLOWS", "build_simulation", "make_run"]

#: ``cell.kind`` -> (module, experiment class, simulation builder)
FLOWS: dict[str, tuple[str, str, str]] = {
    "box": ("granflow.flows.box", "BoxRun", "box_simulation_from_config"),
    "couette": ("granflow.flows.couette", "CouetteRun", "couette_simulation"),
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
