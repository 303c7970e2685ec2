#!/usr/bin/env python3
"""Issue 11's targets measured side by side in one run, on held-out seeds.

Runs the release binary (target/release/cartpole, or $CARTPOLE_BIN):
  1. today's method: the previous default (configs/dqn-64-64-huber.toml) with one separate
     training per seed, one per core (--population 1);
  2. the default config trained as populations (train-dqn --seeds, one population per core);
  3. ten seeds alone (train-dqn --seed k), with each config;
and prints the share solved, the median environment steps to solve, the wall seconds and the
peak memory. Usage: python3 scripts/population_bench.py [--seeds 1000..1100] [--json]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

BIN = os.environ.get("CARTPOLE_BIN", "target/release/cartpole")
OLD = "configs/dqn-64-64-huber.toml"


def run(args):
    start = time.perf_counter()
    out = subprocess.run([BIN, *args, "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout), time.perf_counter() - start


def seeds_run(config, seeds, extra, folder):
    summary, wall = run(["train-dqn", *config, "--seeds", seeds, "--out", folder, "--overwrite", *extra])
    steps = [r["env_steps"] for r in summary["rows"] if r["solved"]]
    return {
        "solved": summary["solved"],
        "seeds": len(summary["rows"]),
        "median_env_steps": statistics.median(steps) if steps else None,
        "wall_seconds": wall,
        "peak_memory_mb": (summary.get("peak_memory_bytes") or 0) / 1e6,
        "replay_mb_per_seed": summary["replay_bytes_per_seed"] / 1e6,
    }


def alone(config, seeds, folder):
    walls = []
    for k in seeds:
        _, wall = run(["train-dqn", *config, "--seed", str(k), "--out", f"{folder}/seed-{k}", "--overwrite"])
        walls.append(wall)
    return statistics.median(walls)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", default="1000..1100")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    start = int(a.seeds.split("..")[0])
    ten = range(start, start + 10)
    with tempfile.TemporaryDirectory() as tmp:
        old = seeds_run(["--config", OLD], a.seeds, ["--population", "1"], f"{tmp}/old")
        new = seeds_run([], a.seeds, [], f"{tmp}/new")
        old["alone_median_wall_seconds"] = alone(["--config", OLD], ten, f"{tmp}/old-alone")
        new["alone_median_wall_seconds"] = alone([], ten, f"{tmp}/new-alone")
    result = {"seeds": a.seeds, "today": old, "default": new}
    if a.json:
        print(json.dumps(result, indent=2))
        return
    print(f"| {a.seeds} | solved | median env steps | wall s, all seeds | median wall s, one seed alone | peak memory |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, r in [("today: 64-64 Huber, one training per seed and core", old), ("default, populations", new)]:
        print(
            f"| {name} | {r['solved']}/{r['seeds']} | {r['median_env_steps']} | {r['wall_seconds']:.1f} | "
            f"{r['alone_median_wall_seconds']:.2f} | {r['peak_memory_mb']:.0f} MB |"
        )
    print(
        f"\nwall ratio (all seeds) {new['wall_seconds'] / old['wall_seconds']:.3f}, "
        f"one seed alone {new['alone_median_wall_seconds'] / old['alone_median_wall_seconds']:.3f}; "
        f"replay {new['replay_mb_per_seed']:.1f} MB per seed"
    )


if __name__ == "__main__":
    sys.exit(main())
