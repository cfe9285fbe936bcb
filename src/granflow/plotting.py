"""Pictures of a state: disks to scale, coloured by spin, with the walls (like figure 2)."""

from __future__ import annotations

import numpy as np

from granflow.engine import P_YLO

__all__ = ["save_snapshot", "snapshot"]


def snapshot(sim, ax=None, cmap="coolwarm", spin_scale=None):
    """Draw the disks of ``sim`` to scale, coloured by spin ``w`` (counter-clockwise positive,
    a symmetric colour scale), with the walls of a Couette cell as thick lines (a chute: its
    floor, and the fixed disks of a bumpy floor in grey). Returns the axes."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection

    if ax is None:
        length = sim.lx
        height = sim.area() / sim.lx
        if getattr(sim, "open_top", False):
            height = float(sim.positions()[:, 1].max()) + 2.0 * sim.radius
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
        if getattr(sim, "open_top", False):
            # a free surface: no lid; the fixed disks of a bumpy floor drawn in grey
            top = float(pos[:, 1].max()) + 2.0 * sim.radius
            walls = (bottom,)
            fixed = getattr(sim, "fixed", np.zeros((0, 2)))
            if len(fixed):
                ax.add_collection(EllipseCollection(
                    np.full(len(fixed), d), np.full(len(fixed), d), np.zeros(len(fixed)),
                    units="xy", offsets=fixed, offset_transform=ax.transData,
                    facecolors="0.6", edgecolors="k", linewidths=0.2,
                ))  # fmt: skip
        else:
            top = sim.upper_wall
            walls = (bottom, top)
        for yw in walls:
            ax.axhline(yw, color="k", linewidth=3)
    ax.set_xlim(0.0, length)
    ax.set_ylim(bottom - 0.5, top + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x / R")
    ax.set_ylabel("y / R")
    cbar = ax.figure.colorbar(disks, ax=ax, fraction=0.03, pad=0.01)
    unit = r"$(g/R)^{1/2}$" if getattr(sim, "open_top", False) else "(U/R)"
    cbar.set_label(r"spin $\omega$ " + unit)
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
