"""Checkpoint speed: seconds to write and to read (all checks included) a box experiment.

    python benchmarks/bench_checkpoint.py              # 10^4, 10^5 and 10^6 disks
    python benchmarks/bench_checkpoint.py 1000 20000   # other sizes

Prints, for each size, the file's size, the write and read times and their rates (MB/s).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from granflow.config import load_config
from granflow.flows import make_run
from granflow.flows.base import load_checkpoint


def measure(n: int, directory: Path) -> dict[str, float]:
    config = load_config({"cell": {"kind": "box", "particles": n, "solid_fraction": 0.4},
                          "run": {"settle": 1, "average": 1}})  # fmt: skip
    exp = make_run(config)
    exp.sim.run(collisions=1)
    path = directory / f"box{n}.gfc"
    t0 = time.perf_counter()
    exp.save_checkpoint(path)
    t1 = time.perf_counter()
    load_checkpoint(path)
    t2 = time.perf_counter()
    size = path.stat().st_size
    path.unlink()
    return {"n": n, "bytes": size, "write_s": t1 - t0, "read_s": t2 - t1}


def main(argv: list[str]) -> int:
    sizes = [int(a) for a in argv] or [10_000, 100_000, 1_000_000]
    print(f"{'disks':>9} {'MB':>8} {'write s':>8} {'MB/s':>7} {'read s':>8} {'MB/s':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            r = measure(n, Path(tmp))
            mb = r["bytes"] / 1e6
            print(f"{n:>9,} {mb:>8.1f} {r['write_s']:>8.3f} {mb / r['write_s']:>7.0f} "
                  f"{r['read_s']:>8.3f} {mb / r['read_s']:>7.0f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
