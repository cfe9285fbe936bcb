"""Smoke test of the benchmark machinery on a tiny system (no timing assertions)."""

from __future__ import annotations

import json
import math

from granflow.bench import (
    CASES,
    calendar_benchmark,
    count_cases,
    format_calendar_table,
    format_table,
    main,
    run_benchmarks,
)

FIELDS = {
    "case": str,
    "n": int,
    "nu": float,
    "restitution": float,
    "tangential_restitution": float,
    "collisions_per_second": float,
    "collisions": int,
    "seconds": float,
    "setup_seconds": float,
    "bytes_per_disk": float,
    "window": float,
    "repeats": int,
    "collisions_per_particle": float,
    "warmup_collisions_per_particle": float,
    "cell_crossings": int,
    "stale_events": int,
    "events_per_second": float,
    "seed": int,
}


def test_run_benchmarks_records():
    seen = []
    records = run_benchmarks(sizes=[200], fractions=[0.5], progress=seen.append, seconds=0.02)
    assert len(records) == count_cases(sizes=[200], fractions=[0.5]) == len(CASES)
    assert seen == records
    assert [r["case"] for r in records] == ["elastic smooth", "rough e=0.8"]
    for rec, (name, e, b) in zip(records, CASES, strict=True):
        assert set(rec) == set(FIELDS)
        for key, kind in FIELDS.items():
            assert isinstance(rec[key], kind), (key, type(rec[key]))
        assert rec["case"] == name
        assert (rec["n"], rec["nu"]) == (200, 0.5)
        assert (rec["restitution"], rec["tangential_restitution"]) == (e, b)
        assert rec["collisions"] > 0
        assert rec["seconds"] > 0.0
        assert math.isfinite(rec["collisions_per_second"]) and rec["collisions_per_second"] > 0
        assert 0.0 < rec["bytes_per_disk"] <= 200.0
    rough = records[1]
    assert 5.0 <= rough["window"] <= 10.0  # short windows keep the cooling gas uniform
    json.dumps(records)
    text = format_table(records)
    assert "elastic smooth" in text and "rough e=0.8" in text


def test_calendar_benchmark_records():
    records = calendar_benchmark([200, 1000], updates=2000, repeats=1)
    # sizes x (the tree's two patterns + the bucket queue's hold)
    assert len(records) == 2 * 3
    kinds = {(r["pattern"], r["variant"]) for r in records}
    assert kinds == {("random", "calendar_update"), ("hold", "calendar_update"),
                     ("hold", "bucket_queue")}  # fmt: skip
    for rec in records:
        assert isinstance(rec["ns_per_update"], float) and rec["ns_per_update"] > 0.0
        if rec["variant"] == "calendar_update":
            assert rec["bytes_per_disk"] == 24.0  # two arrays of 2N: float64 and int32
        else:
            assert 0.0 < rec["bytes_per_disk"] < 100.0
    text = format_calendar_table(records)
    assert "1,000" in text and "hold: bucket_queue" in text


def test_main_json(capsys):
    assert main(["--json", "--sizes", "200", "--fractions", "0.3", "--seconds", "0.01"]) == 0
    records = json.loads(capsys.readouterr().out)
    assert [r["nu"] for r in records] == [0.3, 0.3]
