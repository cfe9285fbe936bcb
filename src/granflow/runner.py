"""Run a config into an output directory: the work behind ``granflow run``.

``DIR`` receives (each written atomically, so no crash leaves a half-written file):

* ``config.toml``: the resolved config (every default filled in);
* ``checkpoint.pkl``: the whole experiment every ``output.checkpoint_every`` collisions per
  particle and at the end; ``resume=True`` continues from it exactly, and with a longer
  ``run.average`` or ``run.average_strain`` extends a finished run's averaging (the result
  equals a run that asked for the longer average from the start);
* ``results.nc``: the results (xarray / netCDF, engine units, ``units`` and ``long_name`` on
  every variable, the resolved config as global attributes);
* ``state.npz``: the final state (:meth:`granflow.simulation.Simulation.load` reads it);
* ``snapshot.png``: the final state drawn to scale, coloured by spin (like figure 2);
* ``trajectory.gsd`` when ``output.gsd_every > 0``.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

from granflow.config import load_config
from granflow.errors import GranflowError
from granflow.flows import make_run
from granflow.flows.base import EXTENDABLE
from granflow.io import write_netcdf, write_text
from granflow.simulation import next_multiple

__all__ = ["make_run", "run_config"]


def run_config(config, outdir, *, resume=False, progress=None, log=print):
    """Run ``config`` (a Config, dict or TOML path) into ``outdir``; returns the results.

    ``progress`` is a callable ``progress(run)`` called as the run advances (the CLI passes a
    progress bar); ``log`` receives one-line messages.
    """
    from granflow.flows.base import load_checkpoint

    config = load_config(config)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    ckpt = outdir / "checkpoint.pkl"
    if resume:
        if not ckpt.exists():
            raise GranflowError(f"--resume: there is no checkpoint in {outdir}")
        exp = load_checkpoint(ckpt)
        grown = _resume_changes(exp.config, config, ckpt, outdir)
        if grown:
            exp.extend(config)
            log(f"extending the averaging: {', '.join(grown)}")
        log(f"resuming from {ckpt} at {exp.cpp:.1f} collisions per particle")
    else:
        exp = make_run(config)
    write_text(outdir / "config.toml", config.to_toml())

    writer = None
    gsd_every = config.output.gsd_every
    if gsd_every > 0:
        from granflow.trajectory import GsdWriter

        path = outdir / "trajectory.gsd"
        writer = GsdWriter(path, mode="a" if resume and path.exists() else "w")
        next_frame = [next_multiple(exp.cpp, gsd_every, exp.sim.n)]

    def step(run):
        if writer is not None and run.cpp >= next_frame[0] - 0.5 / run.sim.n:
            writer.append(run.sim, run.sim.increments)
            next_frame[0] = next_multiple(run.cpp, gsd_every, run.sim.n)
        if progress is not None:
            progress(run)

    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exp.run(callback=step, checkpoint=lambda r: r.save_checkpoint(ckpt),
                checkpoint_every=config.output.checkpoint_every)  # fmt: skip
    for w in caught:
        log(f"warning: {w.message}")
    if writer is not None:
        writer.close()
    exp.save_checkpoint(ckpt)
    results = exp.results()
    results.attrs["run_seconds"] = time.perf_counter() - t0
    write_netcdf(results, outdir / "results.nc")
    exp.sim.save(outdir / "state.npz")
    if config.output.snapshot:
        from granflow.plotting import save_snapshot

        save_snapshot(exp.sim, outdir / "snapshot.png",
                      title=f"{config.cell.kind}, {exp.sim.n} disks")  # fmt: skip
    return results


def _resume_changes(old, new, ckpt, outdir):
    """The settings a resume may change: exactly ``run.average`` and ``run.average_strain``,
    and only upwards (``run.progress`` is not part of the run). Returns the grown ones as
    ``"run.average 500 -> 800"``; any other change is refused, naming the setting."""
    a, b = old.flat(), new.flat()
    grown = []
    for key in sorted(set(a) | set(b)):
        if key == "run.progress" or a.get(key) == b.get(key):
            continue
        section, _, name = key.partition(".")
        if section == "run" and name in EXTENDABLE and key in a and key in b:
            if b[key] < a[key]:
                raise GranflowError(
                    f"--resume: {key} = {b[key]:g} is shorter than the {a[key]:g} {ckpt} was "
                    "run with; an averaging can only be extended"
                )
            grown.append(f"{key} {a[key]:g} -> {b[key]:g}")
            continue
        was = a.get(key, "unset")
        now = b.get(key, "unset")
        raise GranflowError(
            f"--resume: {key} = {now} differs from the {was} {ckpt} was run with (see "
            f"{outdir / 'config.toml'}); only run.average and run.average_strain may change, "
            "to extend the averaging"
        )
    return grown
