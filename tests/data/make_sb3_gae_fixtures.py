"""Writes tests/data/sb3_gae_fixtures.json: Stable-Baselines3's generalised advantage estimates
and returns (`RolloutBuffer.compute_returns_and_advantage`, what its PPO and A2C learn from) on
rollouts drawn here (several lanes, episodes starting mid-rollout, last steps terminal or not,
lambda 1 and 0, gamma 1), which src/learners/policy_gradient/rollout.rs's tests compare bit for
bit.

Made with stable-baselines3 2.9.2 (and the numpy and torch versions recorded in the file):
    python3 -m venv venv && venv/bin/pip install stable-baselines3==2.9.2
    venv/bin/python tests/data/make_sb3_gae_fixtures.py
"""
import json
from importlib.metadata import version
from pathlib import Path

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer

OUT = Path(__file__).parent / "sb3_gae_fixtures.json"


def case(draw, steps, lanes, gamma, gae_lambda, start_chance):
    buffer = RolloutBuffer(
        steps,
        spaces.Box(-1.0, 1.0, (4,), np.float32),
        spaces.Discrete(2),
        device="cpu",
        gamma=gamma,
        gae_lambda=gae_lambda,
        n_envs=lanes,
    )
    rewards = draw.normal(0.5, 1.0, (steps, lanes)).astype(np.float32)
    values = draw.normal(2.0, 3.0, (steps, lanes)).astype(np.float32)
    starts = (draw.uniform(size=(steps, lanes)) < start_chance).astype(np.float32)
    starts[0] = 1.0
    for t in range(steps):
        buffer.add(
            np.zeros((lanes, 4), np.float32),
            np.zeros((lanes, 1)),
            rewards[t],
            starts[t],
            th.tensor(values[t]),
            th.zeros(lanes),
        )
    last_values = draw.normal(2.0, 3.0, lanes).astype(np.float32)
    dones = draw.uniform(size=lanes) < 0.5
    buffer.compute_returns_and_advantage(th.tensor(last_values), dones)
    floats = lambda a: [float(x) for x in np.asarray(a, np.float32).ravel()]
    return {
        "steps": steps,
        "lanes": lanes,
        "gamma": gamma,
        "gae_lambda": gae_lambda,
        "rewards": floats(rewards),
        "values": floats(values),
        "episode_starts": [bool(x) for x in starts.ravel()],
        "last_values": floats(last_values),
        "dones": [bool(x) for x in dones],
        "advantages": floats(buffer.advantages),
        "returns": floats(buffer.returns),
    }


def main():
    draw = np.random.default_rng(2024)
    cases = [
        case(draw, 32, 4, 0.99, 0.95, 0.05),
        case(draw, 128, 8, 0.98, 0.8, 0.02),
        case(draw, 17, 3, 0.999, 1.0, 0.1),
        case(draw, 20, 2, 0.9, 0.0, 0.1),
        case(draw, 16, 1, 1.0, 0.95, 0.2),
    ]
    OUT.write_text(json.dumps({
        "versions": {p: version(p) for p in ("stable-baselines3", "numpy", "torch")},
        "layout": "arrays are [steps, lanes], row-major",
        "cases": cases,
    }) + "\n")


if __name__ == "__main__":
    main()
