"""The film of a run (the paper's film): its GSD trajectory drawn frame by frame.

Each frame shows the disks to scale (their images across the periodic ends too), coloured by
spin or speed on one colour scale for the whole film, the walls where they were at that frame
(the upper wall moves with the normal-stress control: its height is the ``granflow/upper_wall``
entry of each frame's log), the upper wall's motion in x as a marker at U t mod L with an
arrow "U", and a counter of collisions per particle and time. The trajectory is what
:class:`granflow.trajectory.GsdWriter` writes; every frame is read from the file as it is
drawn, so long films need no more memory than one frame (and, for GIF, the encoded frames).

MP4 is written with ffmpeg (matplotlib's FFMpegWriter) when ``ffmpeg`` is on the PATH, GIF
with Pillow otherwise: :func:`choose_output` decides, without the user having to ask.
Files are written atomically.
"""

from __future__ import annotations

import math
import os
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granflow.errors import GranflowError

__all__ = [
    "Film",
    "FilmFrame",
    "Trajectory",
    "choose_output",
    "find_trajectory",
    "frame_indices",
    "write_film",
]

COLOURS = ("spin", "speed")


def find_trajectory(source) -> Path:
    """The GSD file of ``source``: a run directory's ``trajectory.gsd`` or a ``.gsd`` path.
    Raises :class:`GranflowError` (one line) when there is none."""
    path = Path(source)
    if path.is_dir():
        gsd_path = path / "trajectory.gsd"
        if not gsd_path.is_file():
            raise GranflowError(
                f"{path} has no trajectory.gsd: run with output.gsd_every > 0 to record one"
            )
        return gsd_path
    if not path.exists():
        raise GranflowError(f"{path} does not exist")
    return path


@dataclass(frozen=True)
class FilmFrame:
    """One frame in cell coordinates (x in [0, L), the lower wall at ``lower_wall``)."""

    index: int
    x: np.ndarray
    y: np.ndarray
    diameter: np.ndarray
    spin: np.ndarray
    speed: np.ndarray
    time: float
    collisions_per_particle: float
    length: float
    height: float
    lower_wall: float | None  # None in a cell periodic in y
    upper_wall: float | None


class Trajectory:
    """A GSD trajectory written by :class:`granflow.trajectory.GsdWriter`, read frame by frame
    (``len(traj)``, ``traj.frame(i)``); a context manager that closes the file."""

    def __init__(self, path):
        import gsd.hoomd

        self.path = Path(path)
        try:
            self._file = gsd.hoomd.open(str(self.path), mode="r")
            self._n = len(self._file)
        except Exception as err:  # gsd raises RuntimeError, OSError, ... for a bad file
            reason = " ".join(str(err).split()) or type(err).__name__
            raise GranflowError(
                f"{self.path} is not a readable GSD trajectory ({reason})"
            ) from None
        if self._n == 0:
            raise GranflowError(f"{self.path} holds no frames")

    def __len__(self):
        return self._n

    def frame(self, index) -> FilmFrame:
        """Frame ``index`` in cell coordinates."""
        f = self._file[int(index)]
        log = f.log
        length, height = float(f.configuration.box[0]), float(f.configuration.box[1])
        pos = np.asarray(f.particles.position, dtype=np.float64)
        vel = np.asarray(f.particles.velocity, dtype=np.float64)
        n = int(f.particles.N)
        upper = log.get("granflow/upper_wall")
        if upper is not None:
            # the writer centres the cell on the origin: y = -H/2 is the lower wall
            upper = float(np.ravel(upper)[0])
            lower = upper - height
            y = pos[:, 1] + lower + 0.5 * height
        else:
            lower = None
            y = pos[:, 1] + 0.5 * height
        spin = log.get("particles/spin")
        spin = np.zeros(n) if spin is None else np.asarray(spin, dtype=np.float64)
        time = log.get("granflow/time")
        cpp = log.get("granflow/collisions_per_particle")
        return FilmFrame(
            index=int(index),
            x=pos[:, 0] + 0.5 * length,
            y=y,
            diameter=np.asarray(f.particles.diameter, dtype=np.float64),
            spin=spin,
            speed=np.hypot(vel[:, 0], vel[:, 1]),
            time=math.nan if time is None else float(np.ravel(time)[0]),
            collisions_per_particle=(
                f.configuration.step / max(n, 1) if cpp is None else float(np.ravel(cpp)[0])
            ),
            length=length,
            height=height,
            lower_wall=lower,
            upper_wall=upper,
        )

    def _chunk(self, index, name):
        """The chunk ``name`` of frame ``index`` (as the HOOMD schema reads it: from frame 0
        where the frame does not store it), or None if no frame stores it."""
        fl = self._file.file
        for frame in (int(index), 0):
            if fl.chunk_exists(frame=frame, name=name):
                return np.asarray(fl.read_chunk(frame=frame, name=name), dtype=np.float64)
        return None

    def wall_positions(self, indices) -> tuple[np.ndarray, np.ndarray] | None:
        """``(lower, upper)`` wall heights at the frames ``indices`` (cell coordinates), read
        without the particle data; None for a cell periodic in y."""
        lower, upper = [], []
        for i in indices:
            top = self._chunk(i, "log/granflow/upper_wall")
            if top is None:
                return None
            box = self._chunk(i, "configuration/box")
            upper.append(float(top[0]))
            lower.append(float(top[0]) - float(box[1]))
        return np.asarray(lower), np.asarray(upper)

    def close(self):
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def frame_indices(n_frames, max_frames=None) -> np.ndarray:
    """Indices of the frames to draw: all of them, or ``max_frames`` evenly spaced ones from
    the first to the last."""
    if max_frames is None or max_frames >= n_frames:
        return np.arange(n_frames)
    if max_frames < 1:
        raise GranflowError(f"--max-frames = {max_frames} is out of range: must be >= 1")
    if max_frames == 1:
        return np.array([0])
    return np.unique(np.round(np.linspace(0, n_frames - 1, max_frames)).astype(np.int64))


def _run_settings(source) -> dict:
    """The wall speed U and a title from the run directory's config.toml, where there is one."""
    path = Path(source)
    config = path / "config.toml" if path.is_dir() else path.parent / "config.toml"
    try:
        data = tomllib.loads(config.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError):
        return {"wall_speed": 1.0, "title": ""}
    cell = data.get("cell", {})
    title = ""
    if cell.get("kind") == "couette":
        title = f"type-{cell.get('wall', '?')} Couette cell, {cell.get('particles', '?')} disks"
    elif cell.get("kind"):
        title = f"{cell['kind']}, {cell.get('particles', '?')} disks"
    return {"wall_speed": float(cell.get("wall_speed", 1.0)), "title": title}


class Film:
    """The figure of a film and the artists each frame updates (:meth:`draw`).

    ``colour`` is "spin" (w, counter-clockwise positive, symmetric scale) or "speed" (|c|);
    the colour scale is fixed for the film from the 99th percentile over a few frames.
    """

    def __init__(self, traj, indices, colour="spin", wall_speed=1.0, title="", dpi=80):
        import matplotlib.pyplot as plt
        from matplotlib.collections import EllipseCollection

        if colour not in COLOURS:
            raise GranflowError(f"--colour {colour} is not valid: must be one of "
                                f"{', '.join(COLOURS)}")  # fmt: skip
        self.traj = traj
        self.indices = np.asarray(indices)
        self.colour = colour
        self.wall_speed = float(wall_speed)
        probe = [traj.frame(i) for i in np.unique(self.indices[[0, len(self.indices) // 2, -1]])]
        first = probe[0]
        self.length = first.length
        values = np.concatenate([np.abs(self._values(f)) for f in probe])
        scale = float(np.percentile(values, 99.0)) if values.size else 1.0
        scale = scale if scale > 0.0 else 1.0
        # the frame spans every position the walls take in the film, plus a margin
        walls = traj.wall_positions(self.indices)
        if walls is not None:
            y0, y1 = float(walls[0].min()) - 3.0, float(walls[1].max()) + 4.0
        else:
            y0, y1 = 0.0, first.height
        width = 7.0
        height = min(9.0, max(2.5, width * (y1 - y0) / self.length)) + 0.6
        self.fig, self.ax = plt.subplots(figsize=(width + 1.2, height), dpi=dpi)
        self.fig.set_facecolor("white")
        ax = self.ax
        d = first.diameter
        cmap = "coolwarm" if colour == "spin" else "viridis"
        self.disks = EllipseCollection(d, d, np.zeros_like(d), units="xy",
                                       offsets=np.column_stack([first.x, first.y]),
                                       offset_transform=ax.transData, edgecolors="k",
                                       linewidths=0.2, cmap=cmap)  # fmt: skip
        self.disks.set_array(self._values(first))
        self.disks.set_clim(-scale if colour == "spin" else 0.0, scale)
        ax.add_collection(self.disks)
        cbar = self.fig.colorbar(self.disks, ax=ax, fraction=0.04, pad=0.01)
        cbar.set_label(r"spin $\omega$ (U/R)" if colour == "spin" else r"speed $|c|$ (U)")
        self.walls = []
        self.marker = None
        if walls is not None:
            for _ in range(2):
                (line,) = ax.plot([0.0, self.length], [0.0, 0.0], "k-", linewidth=3)
                self.walls.append(line)
            # the upper wall's x position, periodic in L: a marker riding on it at U t mod L
            (self.marker,) = ax.plot([0.0], [0.0], marker="v", color="C3", markersize=9,
                                     linestyle="none")  # fmt: skip
            ya = y1 - 1.2
            ax.annotate("", xy=(0.62 * self.length, ya), xytext=(0.38 * self.length, ya),
                        arrowprops={"arrowstyle": "-|>", "color": "C3"})  # fmt: skip
            ax.text(0.64 * self.length, ya, rf"$U = {self.wall_speed:g}$", color="C3",
                    va="center")  # fmt: skip
        # the counter is the axes' left title, so that the layout leaves room for it
        self.counter = ax.set_title(self.counter_text(first), loc="left", family="monospace",
                                    fontsize="small")  # fmt: skip
        ax.set_xlim(0.0, self.length)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("x / R")
        ax.set_ylabel("y / R")
        if title:
            self.fig.suptitle(title, fontsize="medium")
        self.fig.tight_layout()

    def _values(self, frame):
        return frame.spin if self.colour == "spin" else frame.speed

    @staticmethod
    def counter_text(frame) -> str:
        """The counter shown on ``frame``."""
        time = "" if math.isnan(frame.time) else f"   t = {frame.time:.1f} R/U"
        return f"{frame.collisions_per_particle:8.1f} collisions per particle{time}"

    def draw(self, index) -> FilmFrame:
        """Set the artists to trajectory frame ``index``; returns that frame."""
        f = self.traj.frame(index)
        r = 0.5 * f.diameter
        # the periodic images of the disks that cross x = 0 or x = L
        left = f.x < r
        right = f.x > f.length - r
        x = np.concatenate([f.x, f.x[left] + f.length, f.x[right] - f.length])
        y = np.concatenate([f.y, f.y[left], f.y[right]])
        d = np.concatenate([f.diameter, f.diameter[left], f.diameter[right]])
        v = self._values(f)
        self.disks.set_offsets(np.column_stack([x, y]))
        self.disks.set_widths(d)
        self.disks.set_heights(d)
        self.disks.set_angles(np.zeros_like(d))
        self.disks.set_array(np.concatenate([v, v[left], v[right]]))
        if self.walls:
            for line, yw in zip(self.walls, (f.lower_wall, f.upper_wall), strict=True):
                line.set_ydata([yw, yw])
            phase = 0.0 if math.isnan(f.time) else (self.wall_speed * f.time) % f.length
            self.marker.set_data([phase], [f.upper_wall + 1.0])
        self.counter.set_text(self.counter_text(f))
        return f


def choose_output(output) -> tuple[Path, str, str | None]:
    """``(path, writer, note)`` for the film asked for at ``output``: ``.gif`` is written with
    Pillow, ``.mp4`` with ffmpeg when it is on the PATH and otherwise as a ``.gif`` beside it
    (``note`` says so). Any other suffix raises :class:`GranflowError`."""
    from matplotlib import animation

    path = Path(output)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        return path, "pillow", None
    if suffix == ".mp4":
        if animation.writers.is_available("ffmpeg"):
            return path, "ffmpeg", None
        gif = path.with_suffix(".gif")
        return gif, "pillow", f"ffmpeg is not on the PATH: wrote {gif} instead of {path}"
    raise GranflowError(f"-o {path}: the film must be a .mp4 or .gif file")


def _writer(kind, fps):
    from matplotlib import animation
    from PIL import Image

    if kind == "ffmpeg":
        return animation.FFMpegWriter(fps=fps)

    class PaletteGifWriter(animation.PillowWriter):
        """Pillow's GIF writer keeping each frame as a 256-colour image (a third of the
        memory of RGB; a GIF holds no more colours anyway)."""

        def grab_frame(self, **savefig_kwargs):
            super().grab_frame(**savefig_kwargs)
            self._frames[-1] = (
                self._frames[-1]
                .convert("RGB")
                .quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
            )

    return PaletteGifWriter(fps=fps)


def write_film(source, output, colour="spin", fps=15, max_frames=200, dpi=80, progress=None):
    """Write the film of ``source`` (a run directory or a ``.gsd`` file) to ``output``
    (``.mp4`` or ``.gif``, see :func:`choose_output`), atomically, drawing at most
    ``max_frames`` frames evenly spread over the trajectory at ``fps`` frames per second.
    ``progress(done, total)`` is called after each frame. Returns ``(path, n_frames, note)``.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from granflow.io import atomic_path

    if not (isinstance(fps, int | float) and math.isfinite(fps) and fps > 0):
        raise GranflowError(f"--fps = {fps} is out of range: must be > 0")
    gsd_path = find_trajectory(source)
    path, kind, note = choose_output(output)
    path.parent.mkdir(parents=True, exist_ok=True)
    settings = _run_settings(source)
    with Trajectory(gsd_path) as traj:
        indices = frame_indices(len(traj), max_frames)
        film = Film(traj, indices, colour=colour, wall_speed=settings["wall_speed"],
                    title=settings["title"], dpi=dpi)  # fmt: skip
        writer = _writer(kind, fps)
        try:
            with (
                atomic_path(path) as tmp,
                tempfile.TemporaryDirectory(dir=path.parent, prefix=".granflow-film-") as work,
            ):
                # the writers pick the format from the file name, so write under the real
                # suffix in a private directory, then move it onto the atomic temporary
                out = Path(work) / f"film{path.suffix}"
                with writer.saving(film.fig, str(out), dpi):
                    for k, index in enumerate(indices):
                        film.draw(index)
                        writer.grab_frame()
                        if progress is not None:
                            progress(k + 1, len(indices))
                os.replace(out, tmp)
        finally:
            plt.close(film.fig)
    return path, len(indices), note
