"""Step rates of the reference implementations, for `cartpole bench env`'s reference column.

Each task is made with `gymnasium.make` (so with its time limit and Gymnasium's checkers, as a
user gets it) and stepped with uniformly random actions, drawn beforehand so that only `step`
and `reset` are timed. Run with the versions the fixtures use:

    pip install gymnasium==1.4.0 gymnasium-cartpole-swingup==0.1.8 numpy==2.4.6
    python3 scripts/reference_step_rates.py [--steps 200000] [--json]
"""

import argparse
import json
import time

import gymnasium as gym
import gymnasium_cartpole_swingup  # noqa: F401  (registers CartPoleSwingUp-v0)
import numpy as np

TASKS = {
    "cartpole": ("CartPole-v1", 2),
    "acrobot": ("Acrobot-v1", 3),
    "mountain-car": ("MountainCar-v0", 3),
    "cartpole-swingup": ("CartPoleSwingUp-v0", 3),
    "pendulum": ("Pendulum-v1", 3),
    "mountain-car-continuous": ("MountainCarContinuous-v0", 3),
}
#: The tasks stepped with their continuous action: the discrete actions' values, as float32.
CONTINUOUS = {"CartPoleSwingUp-v0": 1.0, "Pendulum-v1": 2.0, "MountainCarContinuous-v0": 1.0}


def rate(gym_id, actions, steps):
    env = gym.make(gym_id)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    if gym_id in CONTINUOUS:
        high = CONTINUOUS[gym_id]
        drawn = [np.array([(a - 1.0) * high], dtype=np.float32) for a in rng.integers(actions, size=steps)]
    else:
        drawn = [int(a) for a in rng.integers(actions, size=steps)]
    start = time.perf_counter()
    for a in drawn:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--json", action="store_true", help="print {task: steps/s} as JSON")
    args = parser.parse_args()
    if args.json:
        print(json.dumps({name: rate(gym_id, a, args.steps) for name, (gym_id, a) in TASKS.items()}))
        return
    print("| task | reference | steps/s |")
    print("|---|---|---:|")
    for name, (gym_id, actions) in TASKS.items():
        print(f"| {name} | {gym_id} | {rate(gym_id, actions, args.steps):,.0f} |")


if __name__ == "__main__":
    main()
