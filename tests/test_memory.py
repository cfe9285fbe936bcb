"""The state block: copies that keep contents and types, laid out on cache lines."""

import itertools

import numpy as np
import pytest

from granflow.memory import HUGE_PAGE, LINE, PAGE, packed
from granflow.simulation import Simulation


def _arrays(n):
    rng = np.random.default_rng(5)
    return (
        rng.random(n),
        rng.integers(-5, 5, n).astype(np.int32),
        np.arange(n, dtype=np.int8),
        np.full((n, 4), -1, dtype=np.int64),
        np.empty(0),
    )


@pytest.mark.parametrize("n", [1, 37, 300_000])
def test_packed_copies_keep_contents_shapes_and_types(n):
    arrays = _arrays(n)
    out = packed(arrays)
    assert len(out) == len(arrays)
    for a, b in zip(arrays, out, strict=True):
        assert b.dtype == a.dtype and b.shape == a.shape
        assert b.flags.c_contiguous and b.flags.writeable
        np.testing.assert_array_equal(a, b)
        assert not np.shares_memory(a, b)


@pytest.mark.parametrize("n", [37, 300_000])
def test_packed_arrays_are_apart_and_on_their_own_cache_lines(n):
    out = packed(_arrays(n))
    out[0][:] = 7.0  # writing one leaves the others alone
    assert (out[3] == -1).all() and out[2][min(n, 100) - 1] == (min(n, 100) - 1)
    held = [a for a in out if a.nbytes]  # an empty array's address means nothing
    assert all(a.ctypes.data % LINE == 0 for a in held)
    spans = sorted((a.ctypes.data, a.ctypes.data + a.nbytes) for a in held)
    assert all(e <= s for (_, e), (s, _) in itertools.pairwise(spans))


def test_a_large_block_staggers_its_arrays_by_a_line_a_page():
    out = packed(_arrays(300_000))
    assert sum(a.nbytes for a in out) >= HUGE_PAGE
    offsets = [a.ctypes.data % PAGE for a in out[:-1]]  # the last is empty
    assert offsets == [k * LINE for k in range(len(out) - 1)]
    assert out[0].ctypes.data % HUGE_PAGE == 0


def test_the_engine_state_is_packed_and_runs_alike():
    sim = Simulation.box(200, 0.4, seed=3)
    assert all(a.ctypes.data % LINE == 0 for a in sim.state)
    twin = Simulation.box(200, 0.4, seed=3)
    sim.run(collisions=5.0)
    twin.run(collisions=5.0)
    np.testing.assert_array_equal(sim.positions()[0], twin.positions()[0])
