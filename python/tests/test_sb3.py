"""Stable-Baselines3's DQN trained on the project's CartPole is the run it makes on Gymnasium's.

The two environments are bit for bit the same, so everything downstream of them is too: SB3's
DQN with one seed, trained on `cartpole_rl/CartPole-v1` and on Gymnasium's own `CartPole-v1` in
the same process, must see the same episodes and end with the same weights. Unlike a threshold
on one seed's return, this holds on whatever torch is installed (SB3's learning is not
reproducible across torch releases, but it is within one process).
"""

from __future__ import annotations

import gymnasium as gym
import torch

import cartpole_rl  # noqa: F401  (registers the ids)

import stable_baselines3 as sb3
from stable_baselines3.common.monitor import Monitor


def train(env_id: str, steps: int):
    """SB3's DQN (RL Zoo's CartPole-v1 settings, a shorter warm-up) trained for `steps`:
    the weights it started from, its weights after, and its training episodes' returns."""
    env = Monitor(gym.make(env_id))
    model = sb3.DQN(
        "MlpPolicy",
        env,
        learning_rate=2.3e-3,
        batch_size=64,
        buffer_size=100_000,
        learning_starts=500,
        gamma=0.99,
        target_update_interval=10,
        train_freq=64,
        gradient_steps=32,
        exploration_fraction=0.16,
        exploration_final_eps=0.04,
        policy_kwargs={"net_arch": [64, 64]},
        seed=0,
        verbose=0,
    )
    start = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(total_timesteps=steps)
    return start, model.policy.state_dict(), env.get_episode_rewards()


def test_sb3_dqn_runs_identically_on_our_cartpole_and_gymnasiums():
    torch.set_num_threads(1)
    steps = 4_000
    ours_start, ours, ours_returns = train("cartpole_rl/CartPole-v1", steps)
    ref_start, ref, ref_returns = train("CartPole-v1", steps)

    # Something was learned, so equal weights say more than equal initialisations.
    assert len(ours_returns) >= 20, ours_returns
    assert len(set(ours_returns)) > 1, ours_returns
    assert any(not torch.equal(ours_start[k], ours[k]) for k in ours)

    assert ours_returns == ref_returns
    assert ours.keys() == ref.keys()
    for k in ours:
        assert torch.equal(ours_start[k], ref_start[k]), k
        assert torch.equal(ours[k], ref[k]), k
