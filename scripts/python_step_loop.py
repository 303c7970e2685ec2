"""A loop of the Python package's vector steps, for profilers and thread comparisons.

    python scripts/python_step_loop.py [--task cartpole] [--lanes 4096] [--steps 300]
                                       [--threads N] [--seconds S]

Steps the Rust core (`cartpole_rl._core.VecEnv`) directly, with preallocated arrays and
random actions drawn beforehand, so that a profiler sees the step and little else:
`valgrind --tool=callgrind python scripts/python_step_loop.py` counts instructions per lane
step (docs/performance.md, "The Python vector env"). With `--seconds`, it steps for that long instead of `--steps` times and
prints environment steps per second and how many parts the lanes were split into.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import cartpole_rl


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="cartpole")
    parser.add_argument("--lanes", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--threads", type=int, default=None, help="default: one per core")
    parser.add_argument("--seconds", type=float, default=None, help="time the loop instead")
    args = parser.parse_args()

    n = args.lanes
    core = cartpole_rl._core.VecEnv(args.task, n, None, args.threads)
    spec = next(t for t in cartpole_rl.tasks() if t["name"] == args.task)
    obs = np.zeros((n, spec["obs_dim"]), np.float32)
    rewards, terminated, truncated = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)
    core.reset(list(range(n)), obs)
    actions = np.random.default_rng(0).integers(0, spec["actions"], size=(64, n))
    if args.seconds is None:
        for k in range(args.steps):
            core.step(actions[k % 64], obs, rewards, terminated, truncated)
        return
    k, start = 0, time.perf_counter()
    while time.perf_counter() - start < args.seconds:
        core.step(actions[k % 64], obs, rewards, terminated, truncated)
        k += 1
    rate = k * n / (time.perf_counter() - start)
    print(f"{args.task} x {n} lanes, {core.parts} part(s): {rate / 1e6:.1f} M steps/s")


if __name__ == "__main__":
    main()
