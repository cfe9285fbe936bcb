"""Run a granflow sweep on a SLURM (or PBS) cluster through dask-jobqueue.

dask-jobqueue is not a dependency of granflow; install it beside granflow on the login node
(``pip install dask-jobqueue``). This script runs on the login node: it starts the Dask
scheduler in its own process and submits batch jobs, each one single-threaded worker, which
connect back to it. The output directory and the granflow installation must be on a file
system the compute nodes share.

    python sweep_slurm.py sweep_typeB.toml -o /scratch/$USER/sweep --jobs 32 \\
        --queue compute --account myproject --walltime 02:00:00

Wall-time limits: a batch job is killed when its wall time runs out. Each worker is therefore
given ``--lifetime`` (the wall time less a margin) so that it retires on its own before that,
and ``--lifetime-stagger`` so that the workers do not all retire at once; adaptive scaling
(``cluster.adapt``) submits new jobs in their place. A point whose worker retires or dies is
run again elsewhere and continues from its last checkpoint (every
``output.checkpoint_seconds`` of wall time, 60 by default, or ``output.checkpoint_every``
collisions per particle), so keep that well below the wall time. Running the script again after everything stopped skips
the finished points and resumes the others.

Security: the scheduler listens on the cluster network. ``--tls`` (on by default) makes
dask-jobqueue create temporary TLS credentials in ``--shared-temp-directory`` (which the
compute nodes must see), so that only clients and workers holding them can connect; without
TLS any user who can reach the scheduler's port could submit code to your workers.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import dask


def seconds(walltime: str) -> int:
    """'[D-]HH:MM:SS' (or MM:SS) in seconds."""
    days, _, clock = walltime.rpartition("-")
    parts = [int(p) for p in clock.split(":")]
    while len(parts) < 3:
        parts.insert(0, 0)
    h, m, s = parts
    return ((int(days or 0) * 24 + h) * 60 + m) * 60 + s


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", help="sweep file (TOML)")
    parser.add_argument("-o", "--output", required=True, help="output directory (shared)")
    parser.add_argument("--pbs", action="store_true", help="PBS instead of SLURM")
    parser.add_argument("--jobs", type=int, default=16, help="most batch jobs at once")
    parser.add_argument("--queue", help="partition (SLURM) or queue (PBS)")
    parser.add_argument("--account", help="account charged for the jobs")
    parser.add_argument("--walltime", default="02:00:00", help="wall time of each job")
    parser.add_argument("--memory", default="4GB", help="memory of each job")
    parser.add_argument("--interface", help="network interface of the workers, e.g. ib0")
    parser.add_argument("--no-tls", dest="tls", action="store_false", help="no TLS (unsafe)")
    parser.add_argument("--shared-temp-directory", default=os.getcwd(),
                        help="shared directory for the temporary TLS credentials")  # fmt: skip
    args = parser.parse_args(argv)

    try:
        from dask_jobqueue import PBSCluster, SLURMCluster
    except ImportError:
        print("error: this script needs dask-jobqueue: pip install dask-jobqueue", file=sys.stderr)
        return 2

    from granflow._jit import KERNEL_CACHE
    from granflow.sweep import ALLOWED_FAILURES, load_sweep, run_sweep

    sweep = load_sweep(args.sweep)  # every point validated before a job is submitted
    total = seconds(args.walltime)
    margin = min(600, total // 10)  # retire this long before the wall time runs out
    stagger = min(300, total // 20)
    lifetime = ["--lifetime", f"{total - margin - stagger}s", "--lifetime-stagger", f"{stagger}s"]
    cluster_class = PBSCluster if args.pbs else SLURMCluster
    # the scheduler runs in this process: give dying workers' points enough retries
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
                          "distributed.scheduler.worker-saturation": 1.0}):  # fmt: skip
        cluster = cluster_class(
            cores=1,
            processes=1,
            memory=args.memory,
            walltime=args.walltime,
            queue=args.queue,
            account=args.account,
            interface=args.interface,
            security=args.tls,
            shared_temp_directory=args.shared_temp_directory,
            worker_extra_args=lifetime,  # retire before the wall time (see above)
            job_script_prologue=[
                # every worker loads the kernels compiled once into the shared cache
                f"export GRANFLOW_CACHE_DIR={KERNEL_CACHE.parent}",
                "export OMP_NUM_THREADS=1",
            ],
        )
    print(cluster.job_script(), file=sys.stderr)
    cluster.adapt(minimum_jobs=1, maximum_jobs=min(args.jobs, len(sweep.points)))
    from distributed import Client

    with cluster, Client(cluster) as client:
        ds = run_sweep(sweep, Path(args.output), client=client, progress=sys.stderr.isatty(),
                       log=lambda m: print(m, file=sys.stderr))  # fmt: skip
    for line in str(ds.attrs["errors"]).splitlines():
        print(f"failed: {line}", file=sys.stderr)
    print(f"{ds.attrs['points']} points, {ds.attrs['failed']} failed: {args.output}/sweep.nc",
          file=sys.stderr)  # fmt: skip
    return 1 if ds.attrs["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
