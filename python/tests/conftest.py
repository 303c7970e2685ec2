"""Shared pieces of the package's tests: the reference environments and the project's files."""

from __future__ import annotations

import os
import pathlib

import gymnasium as gym
import gymnasium_cartpole_swingup  # noqa: F401  (registers CartPoleSwingUp-v0)
import numpy as np
import pytest

import cartpole_rl

REPO = pathlib.Path(__file__).resolve().parents[2]

#: Every id of ours with the reference id it must match.
IDS = [(spec.env_id, spec.reference_id) for spec in cartpole_rl.TASKS.values()]


class DiscreteTwin(gym.ActionWrapper):
    """A reference with a continuous action stepped with the project's three actions: index a
    is the action space's low bound, 0 or its high bound."""

    def __init__(self, env):
        super().__init__(env)
        self.values = [float(env.action_space.low[0]), 0.0, float(env.action_space.high[0])]
        self.action_space = gym.spaces.Discrete(3)

    def action(self, action):
        return np.array([self.values[int(action)]], dtype=np.float32)


def make_reference(env_id: str, **kwargs):
    """The reference environment for one of our ids, as gymnasium.make builds it."""
    spec = cartpole_rl.TASKS[env_id]
    env = gym.make(spec.reference_id, **kwargs)
    if is_twin(env_id):
        env = DiscreteTwin(env)
    return env


def is_twin(env_id: str) -> bool:
    """Whether the id is the discrete twin of a reference with a continuous action."""
    spec = cartpole_rl.TASKS[env_id]
    return not spec.continuous and any(s.continuous and s.task == spec.task for s in cartpole_rl.TASKS.values())


@pytest.fixture(scope="session")
def cartpole_bin() -> pathlib.Path:
    """The `cartpole` binary: $CARTPOLE_BIN, else the release build of this checkout."""
    path = pathlib.Path(os.environ.get("CARTPOLE_BIN", REPO / "target" / "release" / "cartpole")).resolve()
    assert path.is_file(), f"no cartpole binary at {path}: run `cargo build --release` first or set CARTPOLE_BIN"
    return path
