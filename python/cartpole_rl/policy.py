"""The project's saved models as Python callables."""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from . import _core

__all__ = ["Policy", "load_policy"]


class Policy:
    """A saved model's greedy policy: observations in, action indices out.

    Called with one observation (shape ``(obs_dim,)``) it returns one ``int``; with a batch
    (shape ``(n, obs_dim)``) an ``int64`` array of ``n`` actions. Observations are cast to
    float32, as the tasks return them. The actions are those ``cartpole evaluate`` takes: the
    same Rust code chooses them.
    """

    def __init__(self, core: Any, path: str):
        self._core = core
        self.path = path
        #: The task's ``--env`` name (``cartpole``, ``acrobot``, ...).
        self.task: str = core.task
        #: ``"Q-table"``, ``"DQN"`` or ``"controller"``.
        self.kind: str = core.kind
        #: What made it: ``"Q-table"``, ``"controller"``, or a network checkpoint's learner
        #: (``"DQN"``, ``"CMA-ES"``, ``"GA"``, ``"BC"``, ``"DAgger"``, ``"PPO"``, ``"A2C"``,
        #: ``"REINFORCE"``).
        self.learner: str = core.learner
        self.obs_dim: int = core.obs_dim
        self.actions: int = core.actions
        #: The task's parameters the model was trained with.
        self.parameters: dict = json.loads(core.parameters)

    def __call__(self, observations) -> Any:
        obs = np.ascontiguousarray(observations, dtype=np.float32)
        if obs.ndim == 1:
            return int(self._core.act(obs.reshape(1, -1))[0])
        if obs.ndim != 2:
            raise ValueError(
                f"observations have shape (obs_dim,) or (n, obs_dim) with obs_dim {self.obs_dim}, not {obs.shape}"
            )
        return self._core.act(obs)

    @property
    def continuous(self) -> tuple[float, float] | None:
        """The bounds of the task's continuous action for a policy that acts with it (a
        controller file with ``"action": "continuous"``), else None."""
        return self._core.continuous

    def act_continuous(self, observations) -> Any:
        """The continuous actions ``cartpole evaluate`` steps the task with: for one observation
        a float32 array of shape ``(1,)`` (the action space's), for a batch ``(n, 1)``. A policy
        of discrete actions gives the values they stand for (the bounds and 0). Only on a task
        with a continuous action (``ValueError`` otherwise)."""
        obs = np.ascontiguousarray(observations, dtype=np.float32)
        if obs.ndim == 1:
            return self._core.act_continuous(obs.reshape(1, -1)).reshape(1)
        if obs.ndim != 2:
            raise ValueError(
                f"observations have shape (obs_dim,) or (n, obs_dim) with obs_dim {self.obs_dim}, not {obs.shape}"
            )
        return self._core.act_continuous(obs).reshape(-1, 1)

    def outputs(self, observations) -> np.ndarray:
        """A network model's outputs (its action values, or a policy's action scores) for one
        observation (shape ``(actions,)``) or a batch (shape ``(n, actions)``), float32, as the
        Rust network computes them; the greedy action is the largest. A Q-table or a controller
        has none: ``ValueError``."""
        obs = np.ascontiguousarray(observations, dtype=np.float32)
        if obs.ndim == 1:
            return self._core.outputs(obs.reshape(1, -1))[0]
        if obs.ndim != 2:
            raise ValueError(
                f"observations have shape (obs_dim,) or (n, obs_dim) with obs_dim {self.obs_dim}, not {obs.shape}"
            )
        return self._core.outputs(obs)

    def __repr__(self) -> str:
        return f"Policy({self.kind} on {self.task}, from {self.path!r})"


def load_policy(path: str | os.PathLike) -> Policy:
    """Loads a Q-table file, a DQN checkpoint (its folder or metadata file) or a controller file
    (LQR, the energy-based swing-up) as a policy; a
    shipped model's name (`models()`, or ``models/NAME``) loads the copy built into the package.

    Raises ``FileNotFoundError`` if nothing is at ``path`` and ``ValueError`` with the reason if
    what is there is not a sound model.
    """
    path = os.fspath(path)
    return Policy(_core.load_policy(path), path)
