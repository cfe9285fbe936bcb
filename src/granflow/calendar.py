"""The event calendar: every disk's next event, in time order.

Every disk holds exactly one pending event at its *key*, the earlier of its two event slots
``slots[i, 0]`` and ``slots[i, 1]`` (its predicted collision and cell crossing: the first two
columns of the engine's disk records). Events are processed in the order of ``(key, disk)``:
the smallest time first, ties to the smaller disk index. That order is a pure function of the
keys, so a calendar rebuilt from saved keys replays the run bit for bit.

Two calendars live here.

**The bucket queue** (the engine's; Paul 2007, "A complexity O(1) priority queue for event
driven molecular dynamics simulations", J. Comput. Phys. 221, 615). Time is cut into buckets of
width ``dt``; a ring of ``nb`` buckets covers the near future and one overflow list holds what
lies beyond it. Filing an event appends ``(time, disk)`` to its bucket, ``O(1)``; only the
bucket being worked through is sorted (the *near* list). Entries are never searched for and
deleted: a disk's old entries simply stop matching its key and are dropped when they come up
(lazy invalidation). The sorted near list also tells the engine which disks come next, so it
can fetch their data from memory ahead of time: at 10^6 disks the engine waits on memory, not
on arithmetic. The width adapts (a rebuild, at most once a lap) to keep about
:data:`OCCUPANCY` entries a bucket, and it only changes the speed, never the order.

Storage: entries live in a pool of chunks of :data:`CHUNK` entries; a bucket is a linked list of
chunks. Everything is preallocated (``new_queue``) and bounded: if the pool runs out (only with
many stale entries), the queue is rebuilt from the keys, which keeps one entry a disk.

**The complete binary tree** (DynamO's CBT; Rapaport 1980): a bottom-up tournament over the N
keys, ``O(log N)`` a change. It is kept as the reference the tests check the bucket queue
against and the benchmark compares with (``granflow bench`` calendar table).
"""

from __future__ import annotations

import math

import numpy as np

from granflow._jit import njit

__all__ = [
    "CHUNK",
    "OCCUPANCY",
    "calendar_build",
    "calendar_next",
    "calendar_update",
    "new_calendar",
    "new_queue",
    "queue_advance",
    "queue_consistent",
    "queue_entries",
    "queue_pop",
    "queue_push",
    "queue_rebuild",
    "queue_top",
]

CHUNK = 8  # entries a chunk: 64 bytes of times, one cache line
OCCUPANCY = 16  # entries a bucket the width aims at (below BIG disks)
OCCUPANCY_BIG = 32  # ... and from BIG disks on, where fewer, larger buckets win (measured)
BIG = 100_000
WINDOW = 2  # ring buckets a disk over OCCUPANCY: about 2 mean times to the next event
POOL = 2.5  # pool entries a disk (live entries are about 1.6 a disk in a dense gas)
INBOX = 1024  # most events filed since the last bucket change, not yet in their buckets
ADVANCE_KEEP = 16  # most entries left in the near list when the queue moves on early

# integer state (qi)
QI_CUR = 0  # absolute index of the bucket in the near list
QI_NEAR = 1  # entries in the near list
QI_FREE = 2  # first free chunk (-1: none)
QI_INB = 3  # entries in the ring's buckets
QI_NOVF = 4  # entries in the overflow list
QI_LAP = 5  # entries drained from buckets since the width was last judged
QI_DEFER = 6  # 1: pushes are ignored (the caller rebuilds from the keys afterwards)
QI_REBUILDS = 7  # rebuilds so far (diagnostic)
QI_STEPS = 8  # buckets moved on since the width was last judged
QI_INBOX = 9  # entries in the inbox
QI_OCC = 10  # entries a bucket the width aims at
QI_SIZE = 11
# float state (qf)
QF_WIDTH = 0  # bucket width dt
QF_SIZE = 1

# positions in the queue tuple
Q_T, Q_I, Q_NEXT, Q_FIRST, Q_TAIL, Q_NEAR_T, Q_NEAR_I, Q_IN_T, Q_IN_I, Q_QI, Q_QF = range(11)


# ------------------------------------------------------------------------ the bucket queue
def new_queue(n):
    """Preallocated bucket-queue arrays for ``n`` disks, as the tuple
    ``(q_t, q_i, q_next, b_first, b_tail, near_t, near_i, in_t, in_i, qi, qf)``; empty until
    :func:`queue_rebuild`.

    ``q_t, q_i``: the pool of entries, in chunks; ``q_next``: each chunk's successor in its
    bucket; ``b_first``: each bucket's first chunk and ``b_tail`` its next free slot (-1:
    empty), for the ``nb`` ring buckets and then the overflow list; ``near_*``: the current
    bucket, sorted; ``in_*``: the inbox; ``qi``, ``qf``: the ``QI_*`` and ``QF_*`` scalars."""
    occupancy, nb, nchunk, inbox = _queue_sizes(n)
    qi = np.zeros(QI_SIZE, dtype=np.int64)
    qi[QI_FREE] = -1
    qi[QI_OCC] = occupancy
    return (
        np.empty(nchunk * CHUNK), np.empty(nchunk * CHUNK, dtype=np.int32),
        np.empty(nchunk, dtype=np.int32),
        np.full(nb + 1, -1, dtype=np.int32), np.full(nb + 1, -1, dtype=np.int32),
        np.empty(n + 16), np.empty(n + 16, dtype=np.int32),
        np.empty(inbox), np.empty(inbox, dtype=np.int32),
        qi, np.ones(QF_SIZE),
    )  # fmt: skip


def _queue_sizes(n):
    """Occupancy, ring buckets, pool chunks and inbox entries of the queue of ``n`` disks."""
    occupancy = OCCUPANCY_BIG if n >= BIG else OCCUPANCY
    nb = 16
    while nb < WINDOW * n // occupancy:
        nb *= 2
    nchunk = int(POOL * n) // CHUNK + 16
    # a small system changes buckets every few events; the inbox also holds aside the entries
    # left when the queue moves on early (queue_advance)
    inbox = min(INBOX, n // 4 + ADVANCE_KEEP)
    return occupancy, nb, nchunk, inbox


def queue_nbytes(n):
    """Bytes of the arrays :func:`new_queue` allocates for ``n`` disks (none allocated)."""
    _, nb, nchunk, inbox = _queue_sizes(n)
    return (nchunk * CHUNK * 12 + nchunk * 4 + 2 * (nb + 1) * 4 + (n + 16) * 12 + inbox * 12
            + QI_SIZE * 8 + QF_SIZE * 8)  # fmt: skip


@njit
def _file_batch(q_t, q_i, q_next, b_first, b_tail, qi, qf, ts, ids, m):
    """File entries ``(ts[k], ids[k])``, ``k < m`` (none in the current bucket), into their
    ring buckets or the overflow list; returns how many were filed before the pool ran out.

    One call files a whole batch: numba passes arrays to a call at a price (reference counts)
    that would exceed the filing itself, so the append is written out in this loop."""
    nb = b_first.shape[0] - 1
    width = qf[QF_WIDTH]
    cur = qi[QI_CUR]
    for e in range(m):
        t = ts[e]
        z = t / width
        if z < cur + nb:
            s = np.int64(math.floor(z)) & (nb - 1)
        else:
            s = nb
        k = b_tail[s]
        if k < 0 or k % CHUNK == 0:
            # empty bucket, or its last chunk is full: take a free chunk
            c = qi[QI_FREE]
            if c < 0:
                return e
            qi[QI_FREE] = q_next[c]
            q_next[c] = -1
            if k < 0:
                b_first[s] = c
            else:
                q_next[(k - 1) // CHUNK] = c
            k = c * CHUNK
        q_t[k] = t
        q_i[k] = ids[e]
        b_tail[s] = k + 1
        if s < nb:
            qi[QI_INB] += 1
        else:
            qi[QI_NOVF] += 1
    return m


@njit
def _flush(q, slots, now):
    """File the inbox into the buckets (many independent memory writes at once, where the
    event loop would wait for each); a full pool rebuilds the queue from the keys."""
    q_t, q_i, q_next, b_first, b_tail, _, _, in_t, in_i, qi, qf = q
    m = qi[QI_INBOX]
    qi[QI_INBOX] = 0
    if _file_batch(q_t, q_i, q_next, b_first, b_tail, qi, qf, in_t, in_i, m) < m:
        _refile_all(q, slots, now)


@njit
def _refile_all(q, slots, now):
    """The pool ran out (stale entries fill it): rebuild from the keys at the same width, the
    count of entries a bucket since the width was last judged kept. (Restarting it let the
    width go unjudged for good where the pool runs out every few buckets, as in a bed whose
    events crowd into buckets far too wide: measured, 300 entries a bucket instead of 16.)"""
    qi = q[Q_QI]
    lap = qi[QI_LAP]
    steps = qi[QI_STEPS]
    queue_rebuild(q, slots, now, q[Q_QF][QF_WIDTH])
    qi[QI_LAP] = lap
    qi[QI_STEPS] = steps


@njit
def _near_insert(near_t, near_i, qi, t, i, slots):
    """Insert ``(t, i)`` into the near list (sorted by decreasing ``(t, i)``)."""
    m = qi[QI_NEAR]
    if m == near_t.shape[0]:
        m = _near_compact(near_t, near_i, qi, slots)
    near_t[m] = t
    near_i[m] = i
    qi[QI_NEAR] = m + 1
    _near_sort(near_t, near_i, qi, m)


@njit
def _near_compact(near_t, near_i, qi, slots):
    """Drop stale and repeated entries from the (sorted) near list; returns its length."""
    m = qi[QI_NEAR]
    k = 0
    for a in range(m):
        ta = near_t[a]
        ia = near_i[a]
        if ta != min(slots[ia, 0], slots[ia, 1]):
            continue
        if k > 0 and near_t[k - 1] == ta and near_i[k - 1] == ia:
            continue
        near_t[k] = ta
        near_i[k] = ia
        k += 1
    qi[QI_NEAR] = k
    return k


@njit
def _near_sort(near_t, near_i, qi, start=1):
    """Sort the near list by decreasing ``(t, i)`` (its end is the earliest event), given
    that its first ``start`` entries are sorted already."""
    m = qi[QI_NEAR]
    if m <= 64 or m - start <= 8:
        for a in range(start, m):
            t = near_t[a]
            i = near_i[a]
            k = a
            while k > 0 and (near_t[k - 1] < t or (near_t[k - 1] == t and near_i[k - 1] < i)):
                near_t[k] = near_t[k - 1]
                near_i[k] = near_i[k - 1]
                k -= 1
            near_t[k] = t
            near_i[k] = i
        return
    # stable sorts: by disk, then by time; then reversed
    order = np.argsort(near_i[:m], kind="mergesort")
    ts = near_t[:m][order]
    order2 = np.argsort(ts, kind="mergesort")
    ts = ts[order2]
    ids = near_i[:m][order][order2]
    for a in range(m):
        near_t[a] = ts[m - 1 - a]
        near_i[a] = ids[m - 1 - a]


@njit
def queue_push(q, i, t, now, slots):
    """File disk ``i``'s event at time ``t`` (``inf``: it has none). The disk's key arrays
    must already hold ``t``; older entries of the disk become stale by themselves.

    An event in the current bucket joins the sorted near list at once; any other waits in the
    inbox until the next bucket change (:func:`queue_top`). The engine writes the inbox case
    out in its loop (the common one: a call with the queue's arrays costs more)."""
    qi, qf = q[Q_QI], q[Q_QF]
    if t == math.inf or qi[QI_DEFER] != 0:
        return
    if t / qf[QF_WIDTH] < qi[QI_CUR] + 1:
        _near_insert(q[Q_NEAR_T], q[Q_NEAR_I], qi, t, i, slots)
        return
    m = qi[QI_INBOX]
    if m == q[Q_IN_T].shape[0]:
        _flush(q, slots, now)
        m = qi[QI_INBOX]
    q[Q_IN_T][m] = t
    q[Q_IN_I][m] = i
    qi[QI_INBOX] = m + 1


@njit
def queue_rebuild(q, slots, now, width):
    """Empty the queue and file every disk's key afresh with bucket width ``width``
    (``<= 0``: estimated from the keys, ``qi[QI_OCC]`` events a bucket)."""
    q_t, q_i, q_next, b_first, b_tail, near_t, near_i, _, _, qi, qf = q
    n = slots.shape[0]
    if width <= 0.0 or not math.isfinite(width):
        # events come at about nf / <key - now> a unit time
        s = 0.0
        nf = 0
        for i in range(n):
            k = min(slots[i, 0], slots[i, 1])
            if k < math.inf:
                s += k - now
                nf += 1
        width = qi[QI_OCC] * s / (nf * nf) if nf > 0 and s > 0.0 else 1.0
        # a width far below the time resolution would make empty buckets endless
        width = max(width, 1e-12 * max(abs(now), 1.0))
    qi[QI_REBUILDS] += 1
    far_t = np.empty(n)
    far_i = np.empty(n, dtype=np.int32)
    while True:
        qf[QF_WIDTH] = width
        b_first[:] = -1
        b_tail[:] = -1
        nchunk = q_next.shape[0]
        for c in range(nchunk - 1):
            q_next[c] = c + 1
        q_next[nchunk - 1] = -1
        qi[QI_FREE] = 0
        qi[QI_CUR] = np.int64(math.floor(now / width))
        qi[QI_NEAR] = 0
        qi[QI_INB] = 0
        qi[QI_NOVF] = 0
        qi[QI_LAP] = 0
        qi[QI_STEPS] = 0
        qi[QI_INBOX] = 0
        qi[QI_DEFER] = 0
        cur = qi[QI_CUR]
        m = 0
        nfar = 0
        for i in range(n):
            t = min(slots[i, 0], slots[i, 1])
            if t == math.inf:
                continue
            if t / width < cur + 1:
                near_t[m] = t
                near_i[m] = i
                m += 1
            else:
                far_t[nfar] = t
                far_i[nfar] = i
                nfar += 1
        if _file_batch(q_t, q_i, q_next, b_first, b_tail, qi, qf, far_t, far_i, nfar) == nfar:
            break
        # partly filled chunks in too many buckets: wider buckets need fewer chunks
        width *= 2.0
    qi[QI_NEAR] = m
    _near_sort(near_t, near_i, qi)


@njit
def _take(q_t, q_i, q_next, qi, c, tail, slots, out_t, out_i):
    """Take a bucket's chunks (the first ``c``, the next free slot ``tail``) out of the pool:
    its live entries are copied to ``out_t, out_i`` and its chunks are free again. Returns
    ``(live entries, entries read)``."""
    last = (tail - 1) // CHUNK
    m = 0
    read = 0
    while c >= 0:
        end = tail if c == last else (c + 1) * CHUNK
        read += end - c * CHUNK
        for a in range(c * CHUNK, end):
            t = q_t[a]
            i = q_i[a]
            if t == min(slots[i, 0], slots[i, 1]):
                out_t[m] = t
                out_i[m] = i
                m += 1
        nc = q_next[c]
        q_next[c] = qi[QI_FREE]
        qi[QI_FREE] = c
        c = nc
    return m, read


@njit
def _refile_overflow(q, slots, now):
    """Empty the overflow list and file its live entries again (into the ring where it now
    covers them); stale ones are dropped. Returns False if re-filing ran out of chunks and the
    queue was rebuilt from the keys instead."""
    q_t, q_i, q_next, b_first, b_tail, _, _, _, _, qi, qf = q
    s = b_first.shape[0] - 1
    c = b_first[s]
    tail = b_tail[s]
    b_first[s] = -1
    b_tail[s] = -1
    qi[QI_NOVF] = 0
    if c < 0:
        return True
    nmax = 0
    cc = c
    while cc >= 0:
        nmax += CHUNK
        cc = q_next[cc]
    keep_t = np.empty(nmax)
    keep_i = np.empty(nmax, dtype=np.int32)
    # the chunks are free again before anything is re-filed
    m, _ = _take(q_t, q_i, q_next, qi, c, tail, slots, keep_t, keep_i)
    if _file_batch(q_t, q_i, q_next, b_first, b_tail, qi, qf, keep_t, keep_i, m) < m:
        _refile_all(q, slots, now)
        return False
    return True


@njit
def _new_lap(q, slots, now):
    """At the start of a lap of the ring: judge the width over at least half a lap of buckets
    (a rebuild restarts the count), then bring in the overflow entries the ring now covers.
    Returns True if the queue was rebuilt."""
    qi, qf = q[Q_QI], q[Q_QF]
    nb = q[Q_FIRST].shape[0] - 1
    if 2 * qi[QI_STEPS] >= nb:
        per_bucket = qi[QI_LAP] / qi[QI_STEPS]
        qi[QI_LAP] = 0
        qi[QI_STEPS] = 0
        occupancy = qi[QI_OCC]
        if per_bucket > 4 * occupancy or per_bucket < occupancy / 4:
            f = min(max(occupancy / max(per_bucket, 1e-3), 0.125), 8.0)
            queue_rebuild(q, slots, now, qf[QF_WIDTH] * f)
            return True
    if qi[QI_NOVF] > 0 and not _refile_overflow(q, slots, now):
        return True
    return False


@njit
def queue_top(q, slots, now):
    """``(time, disk)`` of the earliest pending event, without removing it; ``(inf, -1)`` if
    there is none. Stale entries met on the way are dropped; when the near list runs out, the
    queue moves on (:func:`queue_advance`)."""
    qi = q[Q_QI]
    near_t, near_i = q[Q_NEAR_T], q[Q_NEAR_I]
    while True:
        m = qi[QI_NEAR]
        while m > 0:
            i = near_i[m - 1]
            t = near_t[m - 1]
            if t == min(slots[i, 0], slots[i, 1]):
                qi[QI_NEAR] = m
                return t, i
            m -= 1
        qi[QI_NEAR] = 0
        if not queue_advance(q, slots, now):
            return math.inf, -1


@njit
def queue_advance(q, slots, now):
    """Move on by one bucket: file the inbox, step to the next bucket and drain its live
    entries, sorted, into the near list *beneath* the entries still there (which all lie in
    earlier buckets, so the list stays sorted and the order of events is unchanged).

    The engine calls it while a few entries are left, so that the first events of a bucket are
    known, and their data fetched, as early as any others. Up to :data:`ADVANCE_KEEP` entries
    may be left: they wait in the emptied inbox meanwhile (with more than it holds, nothing is
    done). Returns False if it did not move on: too many left, or the ring is empty and there
    are entries left or none in the overflow. It runs once a bucket, so the few calls it makes
    (each passing arrays costs numba reference counts) are not felt."""
    q_t, q_i, q_next, b_first, b_tail, near_t, near_i, in_t, in_i, qi, qf = q
    nb = b_first.shape[0] - 1
    kept = qi[QI_NEAR]
    if kept > in_t.shape[0]:
        return False  # too many left to hold aside in the inbox: not yet
    # file the inbox
    mi = qi[QI_INBOX]
    if mi > 0:
        qi[QI_INBOX] = 0
        if _file_batch(q_t, q_i, q_next, b_first, b_tail, qi, qf, in_t, in_i, mi) < mi:
            _refile_all(q, slots, now)
            return True
    if qi[QI_INB] == 0:
        if qi[QI_NOVF] == 0 or kept > 0:
            return False
        # the ring is empty but the overflow is not: the width is far too small
        queue_rebuild(q, slots, now, 0.0)
        return True
    cur = qi[QI_CUR] + 1
    qi[QI_CUR] = cur
    qi[QI_STEPS] += 1
    s = cur & (nb - 1)
    if s == 0 and _new_lap(q, slots, now):
        return True
    c = b_first[s]
    if c < 0:
        return True
    # the entries left wait in the (empty) inbox while bucket s is drained and sorted
    for a in range(kept):
        in_t[a] = near_t[a]
        in_i[a] = near_i[a]
    tail = b_tail[s]
    b_first[s] = -1
    b_tail[s] = -1
    # the near list holds N + 16: all live entries fit
    m, read = _take(q_t, q_i, q_next, qi, c, tail, slots, near_t, near_i)
    qi[QI_INB] -= read
    qi[QI_LAP] += m
    qi[QI_NEAR] = m
    _near_sort(near_t, near_i, qi)
    for a in range(kept):
        near_t[m + a] = in_t[a]
        near_i[m + a] = in_i[a]
    qi[QI_NEAR] = m + kept
    return True


@njit
def queue_pop(q):
    """Remove the event :func:`queue_top` returned."""
    q[Q_QI][QI_NEAR] -= 1


@njit
def queue_entries(q):
    """Every entry held, live or stale, as ``(times, disks)`` (for checks)."""
    q_t, q_i, q_next, b_first, b_tail, near_t, near_i, in_t, in_i, qi, _ = q
    nb1 = b_first.shape[0]
    total = qi[QI_NEAR] + qi[QI_INBOX] + qi[QI_INB] + qi[QI_NOVF]
    ts = np.empty(total)
    ids = np.empty(total, dtype=np.int64)
    k = 0
    for a in range(qi[QI_NEAR]):
        ts[k] = near_t[a]
        ids[k] = near_i[a]
        k += 1
    for a in range(qi[QI_INBOX]):
        ts[k] = in_t[a]
        ids[k] = in_i[a]
        k += 1
    for s in range(nb1):
        c = b_first[s]
        if c < 0:
            continue
        last = (b_tail[s] - 1) // CHUNK
        while c >= 0:
            end = b_tail[s] if c == last else (c + 1) * CHUNK
            for a in range(c * CHUNK, end):
                ts[k] = q_t[a]
                ids[k] = q_i[a]
                k += 1
            c = q_next[c]
    return ts[:k], ids[:k]


def queue_consistent(q, slots) -> bool:
    """Does every disk with a finite key have a live entry, and do the counters add up?"""
    ts, ids = queue_entries(q)
    qi = q[Q_QI]
    if ts.shape[0] != qi[QI_NEAR] + qi[QI_INBOX] + qi[QI_INB] + qi[QI_NOVF]:
        return False
    keys = np.minimum(slots[:, 0], slots[:, 1])
    live = np.zeros(keys.shape[0], dtype=bool)
    match = ts == keys[ids]
    live[ids[match]] = True
    return bool(np.all(live | ~np.isfinite(keys)))


# ------------------------------------------------------------------- the complete binary tree
def new_calendar(n):
    """Empty tree arrays ``(times, winners)`` for ``n`` disks."""
    return np.full(2 * n, np.inf), np.zeros(2 * n, dtype=np.int32)


@njit
def calendar_build(times, winners, keys):
    """Fill the tree from the disks' event times ``keys`` (length N): node ``k`` has children
    ``2k`` and ``2k + 1``, the leaves are nodes ``N .. 2N - 1``, node 1 holds the earliest."""
    n = keys.shape[0]
    for i in range(n):
        times[n + i] = keys[i]
        winners[n + i] = i
    for k in range(n - 1, 0, -1):
        a = 2 * k
        if times[a] <= times[a + 1]:
            times[k] = times[a]
            winners[k] = winners[a]
        else:
            times[k] = times[a + 1]
            winners[k] = winners[a + 1]


@njit
def calendar_update(times, winners, n, i, key):
    """Set disk ``i``'s next-event time to ``key`` and restore the tree above it (the walk to
    the root stops early where a node is unchanged)."""
    k = n + i
    times[k] = key
    k >>= 1
    while k >= 1:
        a = 2 * k
        ta = times[a]
        tb = times[a + 1]
        if ta <= tb:
            t = ta
            w = winners[a]
        else:
            t = tb
            w = winners[a + 1]
        if times[k] == t and winners[k] == w:
            break
        times[k] = t
        winners[k] = w
        k >>= 1


@njit
def calendar_next(times, winners):
    """``(time, disk)`` of the earliest pending event."""
    return times[1], winners[1]
