"""Stable-Baselines3's DQN trains on the project's CartPole, and its evaluation improves."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cartpole_rl  # noqa: F401  (registers the ids)

import stable_baselines3 as sb3


def mean_return(model, seeds) -> float:
    env = gym.make("cartpole_rl/CartPole-v1")
    total = 0.0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(int(action))
            total += reward
            done = terminated or truncated
    return total / len(seeds)


def test_sb3_dqn_trains_on_our_cartpole_and_improves():
    import torch

    torch.set_num_threads(1)
    env = gym.make("cartpole_rl/CartPole-v1")
    # The RL Zoo's CartPole-v1 DQN hyper-parameters, on a small budget.
    model = sb3.DQN(
        "MlpPolicy",
        env,
        learning_rate=2.3e-3,
        batch_size=64,
        buffer_size=100_000,
        learning_starts=1000,
        gamma=0.99,
        target_update_interval=10,
        train_freq=256,
        gradient_steps=128,
        exploration_fraction=0.16,
        exploration_final_eps=0.04,
        policy_kwargs={"net_arch": [256, 256]},
        seed=0,
        verbose=0,
    )
    seeds = range(10_000, 10_010)
    before = mean_return(model, seeds)
    model.learn(total_timesteps=12_000)
    after = mean_return(model, seeds)
    assert np.isfinite(after)
    assert after > 2 * before and after > 100, (before, after)
