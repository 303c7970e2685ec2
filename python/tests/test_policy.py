"""Saved models loaded with load_policy act as `cartpole evaluate` acts, and damaged ones raise."""

from __future__ import annotations

import json
import shutil
import subprocess

import gymnasium as gym
import numpy as np
import pytest

import cartpole_rl
from conftest import REPO

MODELS = ["q-table.json", "dqn-cartpole-v1", "dqn-acrobot-v1", "dqn-mountain-car-v0", "dqn-cartpole-swingup-v0",
          "ppo-pendulum-v1", "ppo-mountain-car-continuous-v0",
          "lqr-cartpole.json", "energy-swingup.json", "energy-swingup-continuous.json", "energy-pendulum.json"]


def env_id_of(task: str, continuous: bool = False) -> str:
    return next(s.env_id for s in cartpole_rl.TASKS.values() if s.task == task and s.continuous == continuous)


@pytest.mark.parametrize("model", MODELS)
def test_a_loaded_policy_plays_the_episodes_cartpole_evaluate_plays(model, cartpole_bin):
    plays_as_evaluate_plays(REPO / "models" / model, cartpole_bin)


@pytest.mark.parametrize("command", [["train-ga", "--method", "cma-es"], ["train-ga", "--method", "ga"],
                                     ["train-imitation", "--method", "dagger"], ["train-imitation", "--method", "bc"]])
def test_evolved_and_imitating_networks_load_as_the_dqns_do(command, tmp_path, cartpole_bin):
    out = tmp_path / "run"
    subprocess.run([cartpole_bin, *command, "--seed", "1", "--out", out], check=True, capture_output=True, cwd=REPO)
    plays_as_evaluate_plays(out, cartpole_bin)


def test_a_gaussian_policys_checkpoint_acts_with_its_mean_as_evaluate_does(tmp_path, cartpole_bin):
    out = tmp_path / "run"
    subprocess.run([cartpole_bin, "train-pg", "--env", "pendulum", "--total-timesteps", "8192", "--seed", "1",
                    "--out", out], check=True, capture_output=True, cwd=REPO)
    policy = cartpole_rl.load_policy(out)
    assert (policy.task, policy.learner, policy.continuous) == ("pendulum", "PPO", (-2.0, 2.0))
    obs = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 1.0]], dtype=np.float32)
    means = policy.outputs(obs)
    assert means.shape == (2, 1)
    assert list(policy.act_continuous(obs)) == list(np.clip(means[:, 0], -2.0, 2.0))
    plays_as_evaluate_plays(out, cartpole_bin)


def plays_as_evaluate_plays(path, cartpole_bin):
    """The policy `load_policy` makes of `path` plays 12 episodes as `cartpole evaluate` does."""
    policy = cartpole_rl.load_policy(path)
    episodes, seed = 12, 1000
    out = subprocess.run(
        [cartpole_bin, "evaluate", "--model", path, "--episodes", str(episodes), "--seed", str(seed), "--json"],
        check=True,
        capture_output=True,
        text=True,
    )
    report = json.loads(out.stdout)
    assert report["env"] == policy.task
    continuous = policy.continuous is not None
    env = gym.make(env_id_of(policy.task, continuous))
    returns, lengths = [], []
    for i in range(episodes):
        # `cartpole evaluate` seeds episode i with seed + i.
        obs, _ = env.reset(seed=seed + i)
        total, steps, done = 0.0, 0, False
        while not done:
            if continuous:
                action = policy.act_continuous(obs)
                assert action.dtype == np.float32 and action.shape == (1,)
            else:
                action = policy(obs)
                assert isinstance(action, int)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            steps += 1
            done = terminated or truncated
        returns.append(total)
        lengths.append(steps)
    assert lengths == report["lengths"]
    # The same actions give the same rewards; their sum is summed in the same order.
    assert returns == report["returns"]


def test_a_batch_of_observations_gives_one_action_each():
    policy = cartpole_rl.load_policy(REPO / "models" / "dqn-cartpole-v1")
    assert (policy.task, policy.kind, policy.obs_dim, policy.actions) == ("cartpole", "DQN", 4, 2)
    obs = np.random.default_rng(0).uniform(-0.2, 0.2, size=(64, 4)).astype(np.float32)
    batch = policy(obs)
    assert batch.dtype == np.int64 and batch.shape == (64,)
    assert list(batch) == [policy(o) for o in obs]
    assert set(batch.tolist()) <= {0, 1}
    # float64 observations are cast to float32, as the tasks return them
    assert list(policy(obs.astype(np.float64))) == list(batch)


def test_bad_observations_raise_with_the_reason():
    policy = cartpole_rl.load_policy(REPO / "models" / "q-table.json")
    with pytest.raises(ValueError, match="observations of cartpole have 4 values, not 3"):
        policy(np.zeros((2, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="observation 1 holds NaN; observations must be finite"):
        policy(np.array([[0, 0, 0, 0], [0, np.nan, 0, 0]], dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        policy(np.zeros((2, 2, 4), dtype=np.float32))


@pytest.mark.parametrize("model", MODELS)
def test_the_shipped_models_load_in_any_folder(model, tmp_path, monkeypatch):
    # They are built into the package, so a pip-installed user without a checkout has them.
    monkeypatch.chdir(tmp_path)
    built_in = cartpole_rl.load_policy(f"models/{model}")
    from_checkout = cartpole_rl.load_policy(REPO / "models" / model)
    assert built_in.task == from_checkout.task
    env = gym.make(env_id_of(built_in.task))
    obs, _ = env.reset(seed=3)
    for _ in range(50):
        assert built_in(obs) == from_checkout(obs)
        obs, _, terminated, truncated, _ = env.step(built_in(obs))
        if terminated or truncated:
            obs, _ = env.reset()
    assert list(tmp_path.iterdir()) == []


def test_the_shipped_models_are_listed_and_load_by_name(tmp_path, monkeypatch):
    assert cartpole_rl.models() == sorted(p.name for p in (REPO / "models").iterdir() if p.name != "README.md")
    monkeypatch.chdir(tmp_path)
    for name in cartpole_rl.models():
        by_name = cartpole_rl.load_policy(name)
        by_path = cartpole_rl.load_policy(REPO / "models" / name)
        assert by_name.task == by_path.task
        obs = np.zeros(by_name.obs_dim, dtype=np.float32)
        assert by_name(obs) == by_path(obs)
    with pytest.raises(FileNotFoundError):
        cartpole_rl.load_policy("dqn-cartpole")


def test_damaged_or_missing_models_raise_with_the_reason(tmp_path):
    with pytest.raises(FileNotFoundError, match="no model at"):
        cartpole_rl.load_policy(tmp_path / "nothing.json")
    table = tmp_path / "table.json"
    text = (REPO / "models" / "q-table.json").read_text()
    table.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match="table.json"):
        cartpole_rl.load_policy(table)
    table.write_text('{"format": "something-else"}')
    with pytest.raises(ValueError, match="something-else"):
        cartpole_rl.load_policy(table)
    folder = tmp_path / "dqn"
    shutil.copytree(REPO / "models" / "dqn-cartpole-v1", folder)
    weights = next(folder.glob("*.safetensors"))
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(ValueError, match="safetensors"):
        cartpole_rl.load_policy(folder)


def test_refused_calls_leave_their_folder_as_it_was(tmp_path, monkeypatch):
    """Python's entry points refuse as the command line does: without touching the folder."""
    monkeypatch.chdir(tmp_path)
    shutil.copy(REPO / "models" / "q-table.json", "q.json")
    text = (REPO / "models" / "q-table.json").read_text()
    (tmp_path / "truncated.json").write_text(text[: len(text) // 2])
    (tmp_path / "empty").mkdir()

    def tree():
        return sorted(
            (str(p.relative_to(tmp_path)), p.is_dir(), None if p.is_dir() else p.read_bytes())
            for p in tmp_path.rglob("*")
        )

    before = tree()
    refusals = [
        (lambda: cartpole_rl.load_policy("missing.json"), FileNotFoundError, "no model at"),
        (lambda: cartpole_rl.load_policy("truncated.json"), ValueError, "truncated"),
        (lambda: cartpole_rl.load_policy("empty"), ValueError, "empty"),
        (lambda: cartpole_rl.load_policy("q.json")(np.zeros((2, 3))), ValueError, "not 3"),
        (lambda: cartpole_rl.CartPoleRLEnv("pong"), ValueError, "pong"),
        (lambda: cartpole_rl.CartPoleRLEnv("cartpole").reset(seed=-1), ValueError, "2\\*\\*64"),
    ]
    for call, error, message in refusals:
        with pytest.raises(error, match=message):
            call()
        assert tree() == before, f"{call} changed {tmp_path}"
