"""Pictures of a state: disks to scale, coloured by spin, with the walls (like figure 2)."""

from __future__ import annotations

import numpy as np

from granflow.engine import P_YLO

__all__ = ["save_snapshot", "snapshot"]


def snapshot(sim, ax=None, cmap="coolwarm", spin_scale=None):
    """Draw the disks of ``sim`` to scale, coloured by spin ``w`` (counter-clockwise positive,
    a symmetric colour scale), with the walls of a Couette cell as thick lines. Returns the
    axes."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection

    if ax is None:
        length = sim.lx
        height = sim.area() / sim.lx
        width = 10.0
        _, ax = plt.subplots(figsize=(width, max(2.0, min(12.0, width * height / length))))
    pos = sim.positions()
    spin = sim.spins()
    scale = spin_scale or max(float(np.max(np.abs(spin))), 1e-300)
    d = 2.0 * sim.radius
    disks = EllipseCollection(
        np.full(len(pos), d), np.full(len(pos), d), np.zeros(len(pos)), units="xy",
        offsets=pos, offset_transform=ax.transData, cmap=cmap, edgecolors="k",
        linewidths=0.2,
    )  # fmt: skip
    disks.set_array(spin)
    disks.set_clim(-scale, scale)
    ax.add_collection(disks)
    length = sim.lx
    if sim.periodic_y:
        top = sim.area() / length
        bottom = 0.0
    else:
        bottom = float(sim.prm[P_YLO])
        top = sim.upper_wall
        for yw in (bottom, top):
            ax.axhline(yw, color="k", linewidth=3)
    ax.set_xlim(0.0, length)
    ax.set_ylim(bottom - 0.5, top + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x / R")
    ax.set_ylabel("y / R")
    cbar = ax.figure.colorbar(disks, ax=ax, fraction=0.03, pad=0.01)
    cbar.set_label(r"spin $\omega$ (U/R)")
    return ax


def save_snapshot(sim, path, title=None):
    """Write :func:`snapshot` to ``path`` (PNG), atomically."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from granflow.io import atomic_path

    ax = snapshot(sim)
    if title:
        ax.set_title(title)
    fig = ax.figure
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=150, format="png")
    plt.close(fig)
