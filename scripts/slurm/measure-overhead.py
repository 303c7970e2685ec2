#!/usr/bin/env python3
"""The report's three tabular experiments at 30 seeds, locally and through Slurm, side by side.

    python3 scripts/slurm/measure-overhead.py [--binary target/release/cartpole] [--shards 4]

For each sweep file it runs `cartpole sweep FILE` on all cores, then starts the single-node
cluster (scripts/slurm/local-cluster.sh), submits `scripts/slurm/sweep-array.sh` as a job array
of --shards tasks of one CPU each (so the node's CPUs are all used, as the local sweep's threads
are), waits with `sbatch --wait`, runs `cartpole sweep-report`, checks that the table equals the
local one but for wall times, and prints where the time went, from the shards' own logs and
records in the results folder:

- queue and launch: from submitting to the first shard's process starting;
- shard start-up: from a shard's process starting to its first run starting (reading the sweep
  file and its configs, checking the results folder), summed over shards;
- training: the runs' own seconds, summed;
- when each shard started: with one CPU per task, tasks beyond the node's CPUs wait for a
  CPU to come free;
- the end: from the last record to `sbatch --wait` returning (Slurm's polling).

Needs root and Debian's slurm-wlm and munge, like the test in tests/slurm.rs.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SWEEPS = [
    "configs/sweep-q-learning-rate.toml",
    "configs/sweep-q-exploration.toml",
    "configs/sweep-q-buckets.toml",
]
CLUSTER = "/tmp/cartpole-rl-slurm-measure"


def strip_timing(report):
    for key in ("threads", "wall_seconds", "shards"):
        report.pop(key, None)
    for row in report["variants"] + report["runs"]:
        row.pop("wall_seconds", None)
    return report


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binary", default=os.path.join(ROOT, "target/release/cartpole"))
    ap.add_argument("--shards", type=int, default=4)
    args = ap.parse_args()
    binary = os.path.abspath(args.binary)
    cluster = os.path.join(ROOT, "scripts/slurm/local-cluster.sh")
    subprocess.run([cluster, "start", CLUSTER], check=True)
    env = dict(os.environ, SLURM_CONF=f"{CLUSTER}/slurm.conf", CARTPOLE=binary)
    rows = []
    try:
        for sweep in SWEEPS:
            path = os.path.join(ROOT, sweep)
            t0 = time.time()
            local = json.loads(
                subprocess.run([binary, "sweep", path, "--json"], check=True,
                               capture_output=True, text=True).stdout)
            local_s = time.time() - t0
            with tempfile.TemporaryDirectory() as work:
                results = os.path.join(work, "results")
                submitted = time.time()
                subprocess.run(
                    ["sbatch", "--wait", f"--array=1-{args.shards}", "--cpus-per-task=1",
                     "--export=ALL", f"--output={work}/task-%a.out",
                     os.path.join(ROOT, "scripts/slurm/sweep-array.sh"), path, results],
                    check=True, env=env, capture_output=True, text=True)
                returned = time.time()
                report = json.loads(
                    subprocess.run([binary, "sweep-report", results, "--json"], check=True,
                                   capture_output=True, text=True).stdout)
                records = []
                for name in os.listdir(os.path.join(results, "runs")):
                    with open(os.path.join(results, "runs", name)) as f:
                        records.append(json.load(f))
            shards = report["shards"]
            if strip_timing(dict(report)) != strip_timing(dict(local)):
                sys.exit(f"{sweep}: the sharded table differs from the local one")
            first_start = min(s["started"] for s in shards)
            last_record = max(r["finished"] for r in records)
            startup = sum(
                min(r["started"] for r in records if r["shard"] == s["shard"]) - s["started"]
                for s in shards)
            training = sum(r["finished"] - r["started"] for r in records)
            starts = sorted(s["started"] - submitted for s in shards)
            rows.append({
                "sweep": sweep,
                "runs": len(records),
                "local_s": local_s,
                "slurm_s": returned - submitted,
                "starts": starts,
                "startup_s": startup,
                "training_s": training,
                "span_s": last_record - first_start,
                "end_s": returned - last_record,
            })
    finally:
        subprocess.run([cluster, "stop", CLUSTER])
    print(f"| sweep ({args.shards} shards of 1 CPU through Slurm) | runs | local `sweep`, s "
          "| Slurm: submit to `sbatch --wait` return, s | shards started after submit, s "
          "| first shard start to last record, s | shard start-up (sum), s "
          "| training (sum over runs), s | last record to return, s |")
    print("|---|---:|---:|---:|---|---:|---:|---:|---:|")
    for r in rows:
        starts = ", ".join(f"{t:.2f}" for t in r["starts"])
        print(f"| {r['sweep']} | {r['runs']} | {r['local_s']:.2f} | {r['slurm_s']:.2f} "
              f"| {starts} | {r['span_s']:.2f} | {r['startup_s']:.3f} "
              f"| {r['training_s']:.2f} | {r['end_s']:.2f} |")
    print("\nthe tables through Slurm equal the local ones but for wall times")


if __name__ == "__main__":
    main()
