"""Engine benchmark: collisions per second, memory per disk and the event calendar.

    python benchmarks/bench_engine.py            # full run (a few minutes)
    python benchmarks/bench_engine.py --quick    # under a minute
    python benchmarks/bench_engine.py --json     # records as JSON

See :mod:`granflow.bench` for what is timed and how.
"""

from __future__ import annotations

from granflow.bench import main

if __name__ == "__main__":
    raise SystemExit(main())
