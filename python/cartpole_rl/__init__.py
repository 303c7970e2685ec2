"""cartpole-rl for Python: the classic-control tasks exact to their references, a fast vector
env, and the project's trained policies.

Importing the package registers a Gymnasium id for every task::

    import gymnasium as gym
    import cartpole_rl

    env = gym.make("cartpole_rl/CartPole-v1")
    envs = gym.make_vec("cartpole_rl/CartPole-v1", num_envs=4096)
    policy = cartpole_rl.load_policy("dqn-cartpole-v1")     # a shipped model, by name or path
    result = cartpole_rl.train_dqn(task="cartpole", seeds=range(100), out="runs/study")

The ids are those of `cartpole_rl.TASKS`: ``cartpole_rl/CartPole-v1``,
``cartpole_rl/Acrobot-v1``, ``cartpole_rl/MountainCar-v0``, and the tasks with a continuous
action, ``cartpole_rl/CartPoleSwingUp-v0``, ``cartpole_rl/Pendulum-v1`` and
``cartpole_rl/MountainCarContinuous-v0``, each with a discrete twin
(``cartpole_rl/CartPoleSwingUpDiscrete-v0``, ``cartpole_rl/PendulumDiscrete-v1``,
``cartpole_rl/MountainCarContinuousDiscrete-v0``: the bounds and 0, the three actions the
project's discrete learners use).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from . import _core
from .envs import TASKS, CartPoleRLEnv, CartPoleRLVectorEnv, TaskSpec
from .policy import Policy, load_policy
from .train import train_a2c, train_dqn, train_ppo, train_q, train_reinforce, train_sac, train_td3

__all__ = [
    "TASKS",
    "TaskSpec",
    "CartPoleRLEnv",
    "CartPoleRLVectorEnv",
    "Policy",
    "load_policy",
    "models",
    "tasks",
    "train_a2c",
    "train_dqn",
    "train_ppo",
    "train_q",
    "train_reinforce",
    "train_sac",
    "train_td3",
]

__version__ = "0.1.0"


def models() -> list[str]:
    """The names of the shipped models built into the package, each loadable by `load_policy`
    in any folder (a file or folder of that name on disk wins)."""
    return list(_core.models())


def tasks() -> list[dict]:
    """The Rust core's tasks: name, reference, observation and action names, limits."""
    return _core.tasks()


def _register() -> None:
    for spec in TASKS.values():
        if spec.env_id in registry:
            continue
        register(
            id=spec.env_id,
            entry_point="cartpole_rl.envs:CartPoleRLEnv",
            vector_entry_point="cartpole_rl.envs:CartPoleRLVectorEnv",
            max_episode_steps=spec.max_episode_steps,
            reward_threshold=spec.reward_threshold,
            kwargs={"task": spec.task, "continuous": spec.continuous},
        )


_register()
