"""The film (granflow.animate, ``granflow animate``): frames read back from the GSD file in cell
coordinates, walls where each frame has them, the counter, the frame count, GIF output."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import gsd.hoomd
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib import animation
from PIL import Image
from typer.testing import CliRunner

from granflow import animate
from granflow.cli import app
from granflow.engine import P_YLO
from granflow.errors import GranflowError
from granflow.trajectory import GsdWriter

TINY = {
    "cell": {"kind": "couette", "particles": 60, "length": 16.0, "wall": "B",
             "normal_stress": 0.005, "start_solid_fraction": 0.5},
    "run": {"seed": 3, "settle": 20, "average": 30, "strips": 8},
    "output": {"gsd_every": 5.0, "checkpoint_every": 1000, "snapshot": False},
}  # fmt: skip


class FakeSim:
    """What GsdWriter reads of a simulation: two disks between walls (or in a periodic box)."""

    def __init__(self, upper, now, cpp, x, y, periodic_y=False, lower=0.0):
        self.lx = 16.0
        self.radius = 1.0
        self.periodic_y = periodic_y
        self.prm = np.zeros(P_YLO + 1)
        self.prm[P_YLO] = lower
        self.upper_wall = upper
        self.now = now
        self.collisions_per_particle = cpp
        self._pos = np.column_stack([x, y]).astype(np.float64)
        self.material = type("M", (), {"inertia": 0.5})()

    def positions(self):
        return self._pos

    def velocities(self):
        return np.tile([0.5, 0.0], (len(self._pos), 1))

    def spins(self):
        return np.linspace(-0.1, 0.1, len(self._pos))

    def area(self):
        return self.lx * (10.0 if self.periodic_y else self.upper_wall - self.prm[P_YLO])


# the upper wall rises while the lower one stays at y = 0.5
FRAMES = [(10.0, 3.0, 2.0), (11.0, 7.5, 4.5), (12.5, 20.0, 7.0)]  # upper, time, cpp


@pytest.fixture
def synthetic(tmp_path):
    """A run directory whose trajectory.gsd holds three frames of two disks, one of which
    crosses the periodic end x = 0."""
    (tmp_path / "config.toml").write_text(
        '[cell]\nkind = "couette"\nparticles = 2\nlength = 16.0\nwall = "B"\nwall_speed = 2.0\n'
    )
    with GsdWriter(tmp_path / "trajectory.gsd") as writer:
        for step, (upper, now, cpp) in enumerate(FRAMES):
            writer.append(FakeSim(upper, now, cpp, [0.5, 8.0], [3.0, 6.0], lower=0.5), step)
    return tmp_path


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory, time_limit):
    from granflow.runner import run_config

    out = tmp_path_factory.mktemp("tiny_film_run")
    with time_limit(300):
        run_config(TINY, out, log=lambda message: None)
    return out


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def test_frames_in_cell_coordinates(synthetic):
    with animate.Trajectory(synthetic / "trajectory.gsd") as traj:
        assert len(traj) == 3
        for i, (upper, now, cpp) in enumerate(FRAMES):
            f = traj.frame(i)
            assert f.upper_wall == upper
            assert f.lower_wall == pytest.approx(0.5)
            assert f.time == now and f.collisions_per_particle == cpp
            np.testing.assert_allclose(f.x, [0.5, 8.0], atol=1e-5)
            np.testing.assert_allclose(f.y, [3.0, 6.0], atol=1e-5)
            np.testing.assert_allclose(f.diameter, 2.0)
            np.testing.assert_allclose(f.speed, 0.5)
        lower, upper = traj.wall_positions([0, 1, 2])
        np.testing.assert_allclose(upper, [u for u, _, _ in FRAMES])
        np.testing.assert_allclose(lower, 0.5, atol=1e-5)


def test_film_draws_walls_marker_counter_and_images(synthetic):
    with animate.Trajectory(synthetic / "trajectory.gsd") as traj:
        film = animate.Film(traj, [0, 1, 2], wall_speed=2.0)
        lo, hi = film.ax.get_ylim()
        assert lo <= 0.5 - 2.0 and hi >= 12.5 + 2.0  # every wall position is in view
        for i, (upper, now, cpp) in enumerate(FRAMES):
            f = film.draw(i)
            lower_line, upper_line = film.walls
            np.testing.assert_allclose(lower_line.get_ydata(), [0.5, 0.5], atol=1e-5)
            np.testing.assert_allclose(upper_line.get_ydata(), [upper, upper])
            # the marker rides on the upper wall at U t mod L
            (mx,), (my,) = film.marker.get_data()
            assert mx == pytest.approx((2.0 * now) % 16.0)
            assert my == pytest.approx(upper + 1.0)
            assert film.counter.get_text() == animate.Film.counter_text(f)
            assert f"{cpp:.1f} collisions per particle" in film.counter.get_text()
            assert f"t = {now:.1f} R/U" in film.counter.get_text()
            # the disk at x = 0.5 crosses x = 0: it is drawn at x = 16.5 too
            offsets = np.asarray(film.disks.get_offsets())
            assert offsets.shape == (3, 2)
            np.testing.assert_allclose(sorted(offsets[:, 0]), [0.5, 8.0, 16.5], atol=1e-5)
            np.testing.assert_allclose(film.disks.get_array(), [-0.1, 0.1, -0.1])


def test_periodic_box_has_no_walls(tmp_path):
    with GsdWriter(tmp_path / "trajectory.gsd") as writer:
        writer.append(FakeSim(0.0, 1.0, 1.0, [4.0], [5.0], periodic_y=True), 0)
    with animate.Trajectory(tmp_path / "trajectory.gsd") as traj:
        f = traj.frame(0)
        assert f.upper_wall is None and f.lower_wall is None
        assert f.y[0] == pytest.approx(5.0)
        film = animate.Film(traj, [0], colour="speed")
        assert film.walls == [] and film.marker is None
        assert film.ax.get_ylim() == (0.0, 10.0)
        film.draw(0)


def test_frame_indices():
    np.testing.assert_array_equal(animate.frame_indices(5), np.arange(5))
    np.testing.assert_array_equal(animate.frame_indices(5, 10), np.arange(5))
    sub = animate.frame_indices(200, 7)
    assert len(sub) == 7 and sub[0] == 0 and sub[-1] == 199
    assert np.all(np.diff(sub) > 0)
    np.testing.assert_array_equal(animate.frame_indices(9, 1), [0])


def test_gif_from_a_run(tiny_run):
    with gsd.hoomd.open(str(tiny_run / "trajectory.gsd")) as f:
        n = len(f)
        logs = [
            (float(f[i].log["granflow/upper_wall"][0]),
             float(f[i].log["granflow/collisions_per_particle"][0]),
             float(f[i].configuration.box[1]))
            for i in range(n)
        ]  # fmt: skip
    assert n >= 5
    # every frame: the wall where the file has it, the counter from the file's count
    with animate.Trajectory(tiny_run / "trajectory.gsd") as traj:
        film = animate.Film(traj, np.arange(n))
        for i, (upper, cpp, height) in enumerate(logs):
            f = film.draw(i)
            assert film.walls[1].get_ydata()[0] == upper
            assert film.walls[0].get_ydata()[0] == pytest.approx(upper - height, abs=1e-5)
            assert f"{cpp:8.1f} collisions per particle" in film.counter.get_text()
            r = 0.5 * f.diameter
            # every disk lies between the walls of its own frame (float32 positions)
            assert np.all(f.y >= f.lower_wall + r - 1e-4)
            assert np.all(f.y <= f.upper_wall - r + 1e-4)
    seen = []
    path, frames, note = animate.write_film(
        tiny_run, tiny_run / "film.gif", max_frames=4, dpi=40,
        progress=lambda done, total: seen.append((done, total)),
    )  # fmt: skip
    assert path == tiny_run / "film.gif" and note is None and frames == 4
    assert seen == [(1, 4), (2, 4), (3, 4), (4, 4)]
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        assert gif.n_frames == 4
    assert not [p for p in tiny_run.iterdir() if p.name.startswith(".")]  # no temporary left


def test_mp4_without_ffmpeg_becomes_gif(synthetic, monkeypatch):
    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    path, frames, note = animate.write_film(synthetic, synthetic / "film.mp4", dpi=30)
    assert path == synthetic / "film.gif" and frames == 3
    assert note == f"ffmpeg is not on the PATH: wrote {path} instead of {synthetic / 'film.mp4'}"
    assert not (synthetic / "film.mp4").exists()
    with Image.open(path) as gif:
        assert gif.n_frames == 3
    # with ffmpeg on the PATH the .mp4 is kept and written by ffmpeg
    monkeypatch.setattr(animation.writers, "is_available", lambda name: name == "ffmpeg")
    assert animate.choose_output(synthetic / "x.mp4") == (synthetic / "x.mp4", "ffmpeg", None)


def test_film_errors(tmp_path, synthetic):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(GranflowError, match=r"has no trajectory\.gsd"):
        animate.write_film(empty, empty / "f.gif")
    assert not (empty / "f.gif").exists()
    with pytest.raises(GranflowError, match="does not exist"):
        animate.write_film(tmp_path / "nowhere", tmp_path / "f.gif")
    with pytest.raises(GranflowError, match=r"must be a \.mp4 or \.gif"):
        animate.write_film(synthetic, synthetic / "film.avi")
    with pytest.raises(GranflowError, match="--colour"):
        animate.write_film(synthetic, synthetic / "film.gif", colour="red")
    with pytest.raises(GranflowError, match="--fps"):
        animate.write_film(synthetic, synthetic / "film.gif", fps=0)
    bad = tmp_path / "bad.gsd"
    bad.write_text("not gsd")
    with pytest.raises(GranflowError, match="not a readable GSD trajectory"):
        animate.Trajectory(bad)


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def assert_one_line_error(result, *needles):
    assert result.exit_code == 2, result.output
    text = result.output.strip()
    assert "Traceback" not in text
    assert len(text.splitlines()) == 1, text
    for needle in needles:
        assert needle in text, text


def test_cli_animate(synthetic, tmp_path, monkeypatch):
    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    result = invoke("animate", synthetic, "-o", synthetic / "f.mp4", "--fps", 5, "--no-progress")
    assert result.exit_code == 0, result.output
    assert result.stdout.strip() == str(synthetic / "f.gif")
    assert "ffmpeg is not on the PATH" in result.stderr
    with Image.open(synthetic / "f.gif") as gif:
        assert gif.n_frames == 3
        assert gif.info["duration"] == 200  # 5 frames per second
    result = invoke("animate", synthetic, "--max-frames", 2, "--colour", "speed", "--no-progress")
    assert result.exit_code == 0, result.output
    with Image.open(synthetic / "film.gif") as gif:  # the default name, as a GIF
        assert gif.n_frames == 2


def test_cli_animate_errors(synthetic, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert_one_line_error(invoke("animate", empty), "no trajectory.gsd", "gsd_every")
    assert_one_line_error(invoke("animate", tmp_path / "none"), "does not exist")
    assert_one_line_error(invoke("animate", synthetic, "--colour", "red"), "--colour red")
    assert_one_line_error(invoke("animate", synthetic, "--max-frames", 0), "--max-frames")
    assert_one_line_error(invoke("animate", synthetic, "--fps", -1), "--fps")
    assert_one_line_error(invoke("animate", synthetic, "-o", tmp_path / "f.avi"), ".mp4 or .gif")
