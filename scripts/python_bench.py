"""Step rates of the Python package beside Gymnasium's and EnvPool's, measured side by side.

    python scripts/python_bench.py [--seconds S] [--repeats R] [--json]

Measures, for CartPole-v1, in this order and `--repeats` times each, alternating:
- one environment through `gymnasium.make`: microseconds per `step` (Gymnasium's CartPole-v1
  against `cartpole_rl/CartPole-v1`, both with make's wrappers);
- vector environments at 256 and 4,096 lanes: environment steps per second of Gymnasium's own
  vectorised CartPole (`make_vec(..., vectorization_mode="vector_entry_point")`), EnvPool's
  (if it is installed) and ours (`make_vec("cartpole_rl/CartPole-v1")`, with copy=True, the
  default, and copy=False);
- a pickle round trip (`pickle.loads(pickle.dumps(env))`) of one environment mid-episode (ten
  steps in), through `gymnasium.make` and unwrapped, and through `gymnasium.make` after the
  episode's first step, when Gymnasium's `PassiveEnvChecker` still holds the reset's observation
  (it keeps it until the second step, to check that the env does not reuse its arrays):
  microseconds each.
Actions are uniform random, drawn beforehand. Prints the median of the repeats and the ratios
the Python package's targets name.
"""

from __future__ import annotations

import argparse
import json
import pickle
import statistics
import time

import gymnasium as gym
import numpy as np

import cartpole_rl  # noqa: F401  (registers the ids)

try:
    import envpool
except ImportError:  # measured only where it is installed
    envpool = None


def single_step_us(env_id: str, seconds: float) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    step, k = env.step, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(200):
            _, _, terminated, truncated, _ = step(k & 1)
            k += 1
            if terminated or truncated:
                env.reset()
    return (time.perf_counter() - start) / k * 1e6


#: The pickle measurements: (key suffix, steps into the episode, unwrapped).
PICKLED = [("", 10, False), (", unwrapped", 10, True), (", after the first step", 1, False)]


def pickle_us(env_id: str, steps: int, unwrapped: bool, seconds: float) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    for k in range(steps):
        env.step(k & 1)
    if unwrapped:
        env = env.unwrapped
    k = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(100):
            pickle.loads(pickle.dumps(env))
        k += 100
    return (time.perf_counter() - start) / k * 1e6


def vector_rate(make, lanes: int, seconds: float, pool: bool) -> float:
    env = make(lanes)
    if pool:
        env.reset()  # EnvPool seeds at construction
    else:
        env.reset(seed=0)
    dtype = np.int32 if pool else np.int64
    actions = np.random.default_rng(0).integers(0, 2, size=(64, lanes)).astype(dtype)
    k = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(actions[k % 64])
        k += 1
    return k * lanes / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="measurements of each, alternating")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()

    makers = {
        "gymnasium": lambda n: gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point"),
        "ours": lambda n: gym.make_vec("cartpole_rl/CartPole-v1", num_envs=n),
        "ours, copy=False": lambda n: gym.make_vec("cartpole_rl/CartPole-v1", num_envs=n, copy=False),
    }
    if envpool is not None:
        makers["envpool"] = lambda n: envpool.make("CartPole-v1", env_type="gymnasium", num_envs=n)

    single = {"gymnasium": [], "ours": []}
    pickled = {f"{who}{how}": [] for who in ("gymnasium", "ours") for how, _, _ in PICKLED}
    vector = {(name, n): [] for name in makers for n in (256, 4096)}
    ids = {"gymnasium": "CartPole-v1", "ours": "cartpole_rl/CartPole-v1"}
    for _ in range(args.repeats):
        single["gymnasium"].append(single_step_us("CartPole-v1", args.seconds))
        single["ours"].append(single_step_us("cartpole_rl/CartPole-v1", args.seconds))
        for how, steps, unwrapped in PICKLED:
            for who, env_id in ids.items():
                pickled[who + how].append(pickle_us(env_id, steps, unwrapped, args.seconds / 2))
        for n in (256, 4096):
            for name, make in makers.items():
                vector[(name, n)].append(vector_rate(make, n, args.seconds, name == "envpool"))

    med = statistics.median
    result = {
        "single_step_us": {k: med(v) for k, v in single.items()},
        "single_step_us_all": single,
        "pickle_us": {k: med(v) for k, v in pickled.items()},
        "pickle_us_all": pickled,
        "vector_steps_per_s": {f"{name} x {n}": med(v) for (name, n), v in vector.items()},
        "vector_steps_per_s_all": {f"{name} x {n}": v for (name, n), v in vector.items()},
        "envpool": getattr(envpool, "__version__", None),
        "gymnasium": gym.__version__,
    }
    ours_4096 = result["vector_steps_per_s"]["ours x 4096"]
    result["ratios"] = {
        "single step, gymnasium / ours (target >= 3)": result["single_step_us"]["gymnasium"] / result["single_step_us"]["ours"],
        "vector 4096, ours / gymnasium (target >= 10)": ours_4096 / result["vector_steps_per_s"]["gymnasium x 4096"],
    }
    if envpool is not None:
        result["ratios"]["vector 4096, ours / envpool (target >= 50)"] = ours_4096 / result["vector_steps_per_s"]["envpool x 4096"]
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"single env step (gymnasium.make): Gymnasium {result['single_step_us']['gymnasium']:.2f} us, "
          f"ours {result['single_step_us']['ours']:.2f} us")
    for key, us in result["pickle_us"].items():
        print(f"pickle round trip, {key}: {us:.1f} us")
    for key, rate in result["vector_steps_per_s"].items():
        print(f"vector {key:24s} {rate / 1e6:8.2f} M steps/s")
    for key, ratio in result["ratios"].items():
        print(f"{key}: {ratio:.1f}x")


if __name__ == "__main__":
    main()
