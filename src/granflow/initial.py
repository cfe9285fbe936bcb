"""Starting configurations: where the disks begin and how fast they move.

* :func:`random_box_positions`: non-overlapping disks in a periodic box, by random sequential
  addition below ``nu = 0.45`` (close to the 2-D RSA jamming limit 0.547 it slows down), and a
  randomly perturbed, randomly filled triangular lattice above, up to ``nu = 0.85``.
* :func:`perturbed_square_lattice`: the Couette start of the paper (section 2): "particles
  arranged in a randomly perturbed square lattice".
* :func:`maxwellian_velocities`: Gaussian velocities at a given temperature with zero total
  momentum, spins at the same temperature (``beta R^2 <w^2> = <u^2>``).
* :func:`spatial_order`: a Morton (Z-curve) order of the disks, so that neighbours in space are
  neighbours in memory.
"""

from __future__ import annotations

import math

import numpy as np

from granflow._jit import njit

RSA_LIMIT = 0.45
LATTICE_LIMIT = 0.85
CLOSE_PACKING = math.pi / (2.0 * math.sqrt(3.0))


@njit
def _rsa(n, lx, ly, radius, seed, max_tries):
    np.random.seed(seed)
    sigma2 = 4.0 * radius * radius
    nx = max(int(lx / (2.0 * radius)), 1)
    ny = max(int(ly / (2.0 * radius)), 1)
    cw = lx / nx
    ch = ly / ny
    head = -np.ones(nx * ny, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    x = np.empty(n)
    y = np.empty(n)
    placed = 0
    tries = 0
    while placed < n:
        tries += 1
        if tries > max_tries:
            return x, y, placed
        px = np.random.random() * lx
        py = np.random.random() * ly
        cx = min(int(px / cw), nx - 1)
        cy = min(int(py / ch), ny - 1)
        ok = True
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                ccx = (cx + dx) % nx
                ccy = (cy + dy) % ny
                k = head[ccy * nx + ccx]
                while k >= 0:
                    rx = x[k] - px
                    ry = y[k] - py
                    rx -= lx * round(rx / lx)
                    ry -= ly * round(ry / ly)
                    if rx * rx + ry * ry < sigma2 * (1.0 + 1e-9):
                        ok = False
                        break
                    k = nxt[k]
                if not ok:
                    break
            if not ok:
                break
        if ok:
            x[placed] = px
            y[placed] = py
            c = cy * nx + cx
            nxt[placed] = head[c]
            head[c] = placed
            placed += 1
    return x, y, placed


def _best_lattice(n, lx, ly):
    """The triangular-like lattice commensurate with the periodic box that has at least n sites
    and the largest nearest-site distance: ``(dmin, rows, cols, ax, ay)``."""
    best = None
    for rows in range(2, 2 * int(math.sqrt(n * ly / lx)) + 8, 2):
        cols = math.ceil(n / rows)
        ax = lx / cols
        ay = ly / rows
        dmin = min(ax, math.hypot(0.5 * ax, ay), 2.0 * ay)
        if best is None or dmin > best[0]:
            best = (dmin, rows, cols, ax, ay)
    return best


def max_start_fraction(n, aspect=1.0, radius=1.0):
    """Highest solid fraction the random start reaches for ``n`` disks in a box of aspect
    ``Ly / Lx``: the lattice of :func:`_best_lattice` with its sites one diameter apart."""
    lx = 1.0
    dmin = _best_lattice(n, lx, aspect * lx)[0]
    # scale the box so that dmin = 2R: nu = n pi R^2 / (Lx Ly)
    scale = 2.0 * radius / dmin
    return min(n * math.pi * radius**2 / (aspect * (lx * scale) ** 2), LATTICE_LIMIT)


def _triangular_lattice(n, lx, ly, radius, rng):
    """n sites of :func:`_best_lattice` taken at random, each disk then moved at random by less
    than half the free space, so no two overlap."""
    dmin, rows, cols, ax, ay = _best_lattice(n, lx, ly)
    if dmin < 2.0 * radius * (1.0 + 1e-9):
        return None
    j, i = np.divmod(np.arange(rows * cols), cols)
    sx = (i + 0.5 * (j % 2)) * ax
    sy = (j + 0.5) * ay
    pick = np.sort(rng.choice(rows * cols, size=n, replace=False))
    slack = 0.5 * (dmin - 2.0 * radius) * (1.0 - 1e-9)
    ang = rng.uniform(0.0, 2.0 * math.pi, n)
    rad = slack * np.sqrt(rng.uniform(0.0, 1.0, n))
    x = (sx[pick] + rad * np.cos(ang)) % lx
    y = (sy[pick] + rad * np.sin(ang)) % ly
    return x, y


def random_box_positions(n, lx, ly, radius, rng):
    """``n`` non-overlapping disk centres in the periodic box ``[0, lx) x [0, ly)``."""
    nu = n * math.pi * radius**2 / (lx * ly)
    if nu <= RSA_LIMIT:
        seed = int(rng.integers(0, 2**31 - 1))
        x, y, placed = _rsa(n, lx, ly, radius, seed, 200 * n + 10_000)
        if placed == n:
            return x, y
    out = _triangular_lattice(n, lx, ly, radius, rng)
    if out is None:
        from granflow.errors import ConfigError

        top = max_start_fraction(n, ly / lx, radius)
        raise ConfigError(
            f"cell.solid_fraction = {nu:.4f} cannot be reached by the random start with {n} "
            f"disks in this box: at most {top:.4f} (close packing is {CLOSE_PACKING:.4f})",
            key="cell.solid_fraction",
        )
    return out


def perturbed_square_lattice(n, length, height, radius, rng, y_margin=0.0):
    """The paper's Couette start: a square lattice filling ``[0, length) x [y_margin,
    height - y_margin]``, each disk randomly perturbed within its free space. Returns ``(x, y)``
    or raises ``ValueError`` if the disks do not fit."""
    best = None
    usable = height - 2.0 * y_margin - 2.0 * radius
    for cols in range(1, int(length / (2.0 * radius)) + 1):
        rows = math.ceil(n / cols)
        ax = length / cols
        ay = usable / (rows - 1) if rows > 1 else math.inf
        d = min(ax, ay)
        if best is None or d > best[0]:
            best = (d, rows, cols, ax, ay)
    if best is None or best[0] < 2.0 * radius * (1.0 + 1e-9):
        raise ValueError(
            f"{n} disks do not fit in a square lattice of length {length:g} and height "
            f"{height:g}: lower cell.start_solid_fraction or the number of particles"
        )
    d, rows, cols, ax, ay = best
    j, i = np.divmod(np.arange(rows * cols), cols)
    sx = (i + 0.5) * ax
    sy = y_margin + radius + (j * ay if rows > 1 else 0.5 * usable + 0.0 * j)
    pick = np.sort(rng.choice(rows * cols, size=n, replace=False))
    slack = 0.5 * (min(d, 4.0 * radius) - 2.0 * radius) * (1.0 - 1e-9)
    x = (sx[pick] + rng.uniform(-1.0, 1.0, n) * slack / math.sqrt(2.0)) % length
    y = sy[pick] + rng.uniform(-1.0, 1.0, n) * slack / math.sqrt(2.0)
    y = np.clip(y, y_margin + radius, height - y_margin - radius)
    return x, y


def maxwellian_velocities(n, temperature, beta, radius, rng):
    """Velocities with ``<u^2> = <v^2> = temperature`` exactly, zero total momentum, and spins
    with ``beta R^2 <w^2> = temperature`` (equipartition)."""
    u = rng.normal(0.0, 1.0, n)
    v = rng.normal(0.0, 1.0, n)
    w = rng.normal(0.0, 1.0, n)
    if n > 1:
        u -= u.mean()
        v -= v.mean()
    su = math.sqrt(temperature / max(np.mean(u * u), 1e-300))
    sv = math.sqrt(temperature / max(np.mean(v * v), 1e-300))
    sw = math.sqrt(temperature / (beta * radius**2) / max(np.mean(w * w), 1e-300))
    return u * su, v * sv, w * sw


def _interleave(a):
    a = a.astype(np.uint64) & np.uint64(0xFFFFFFFF)
    a = (a | (a << np.uint64(16))) & np.uint64(0x0000FFFF0000FFFF)
    a = (a | (a << np.uint64(8))) & np.uint64(0x00FF00FF00FF00FF)
    a = (a | (a << np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    a = (a | (a << np.uint64(2))) & np.uint64(0x3333333333333333)
    a = (a | (a << np.uint64(1))) & np.uint64(0x5555555555555555)
    return a


def spatial_order(x, y, cell_size):
    """Permutation that puts the disks in Morton (Z-curve) order of their cells."""
    cx = np.floor(x / cell_size).astype(np.int64)
    cy = np.floor((y - y.min()) / cell_size).astype(np.int64)
    key = _interleave(cx) | (_interleave(cy) << np.uint64(1))
    return np.argsort(key, kind="stable")
