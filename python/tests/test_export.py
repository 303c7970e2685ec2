"""`cartpole export --format onnx`: ONNX Runtime runs every kind of network model as the Rust
policy does. On a million observations its actions are the policy's, but where the two best
outputs are within 1e-6 of each other (such states counted apart), and its outputs are within
1e-6 of the Rust network's, relative to their size (absolute below 1)."""

from __future__ import annotations

import subprocess

import numpy as np
import onnxruntime as ort
import pytest

import cartpole_rl
from conftest import REPO

STATES = 1_000_000
TOLERANCE = 1e-6


def states(task: str, seed: int) -> np.ndarray:
    """Observations drawn uniformly from half again the task's plausible range of each value."""
    spec = next(t for t in cartpole_rl.tasks() if t["name"] == task)
    lo, hi = np.array(spec["obs_ranges"]).T
    mid, half = (lo + hi) / 2, (hi - lo) * 0.75
    rng = np.random.default_rng(seed)
    return rng.uniform(mid - half, mid + half, size=(STATES, len(lo))).astype(np.float32)


def exported_run(model, out, cartpole_bin):
    """The model exported to ONNX into `out`, run by ONNX Runtime (one thread) on a million
    states: the policy, the states, the runtime's outputs and actions."""
    subprocess.run([cartpole_bin, "export", "--model", model, "--format", "onnx", "--out", out],
                   check=True, capture_output=True, cwd=REPO)
    policy = cartpole_rl.load_policy(model)
    obs = states(policy.task, 7)
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    runtime = ort.InferenceSession(str(out / "policy.onnx"), options, providers=["CPUExecutionProvider"])
    outputs, actions = runtime.run(["outputs", "action"], {"observation": obs})
    return policy, obs, outputs, actions


def export_and_compare(model, out, cartpole_bin) -> dict:
    policy, obs, outputs, actions = exported_run(model, out, cartpole_bin)
    want = policy.outputs(obs)
    assert outputs.shape == want.shape and outputs.dtype == np.float32
    error = np.abs(outputs - want) / np.maximum(np.abs(want), 1.0)
    assert error.max() <= TOLERANCE, f"{model}: outputs off by {error.max():.3g} relative"
    best_two = np.sort(want, axis=1)[:, -2:]
    near = best_two[:, 1] - best_two[:, 0] <= TOLERANCE * np.maximum(np.abs(best_two[:, 1]), 1.0)
    greedy = policy(obs)
    differ = actions != greedy
    assert not np.any(differ & ~near), f"{model}: {np.sum(differ & ~near)} actions differ apart from near ties"
    return {"near_ties": int(near.sum()), "differing_at_near_ties": int(differ.sum()),
            "bit_equal_outputs": float(np.mean(outputs == want))}


@pytest.mark.parametrize("model", ["dqn-cartpole-v1", "dqn-acrobot-v1", "dqn-mountain-car-v0"])
def test_the_shipped_dqns_run_in_onnx_runtime_as_in_rust(model, tmp_path, cartpole_bin):
    # ReLU networks; MountainCar's scales its observation inside the graph.
    export_and_compare(REPO / "models" / model, tmp_path, cartpole_bin)


@pytest.mark.parametrize("command", [["train-pg", "--method", "ppo"], ["train-ga", "--method", "cma-es"],
                                     ["train-imitation", "--method", "dagger"]])
def test_other_learners_networks_run_in_onnx_runtime_as_in_rust(command, tmp_path, cartpole_bin):
    run = tmp_path / "run"
    subprocess.run([cartpole_bin, *command, "--seed", "0", "--out", run], check=True, capture_output=True, cwd=REPO)
    export_and_compare(run / "best", tmp_path / "onnx", cartpole_bin)


def test_a_table_or_a_controller_has_no_outputs():
    for model in ["q-table.json", "lqr-cartpole.json"]:
        policy = cartpole_rl.load_policy(REPO / "models" / model)
        with pytest.raises(ValueError, match="has no outputs"):
            policy.outputs(np.zeros(4, dtype=np.float32))


def test_a_sac_actor_runs_in_onnx_runtime_with_its_continuous_action(tmp_path, cartpole_bin):
    # Its outputs (the mean and the log standard deviation) as the Rust network's; its action,
    # tanh of the mean scaled onto the torque's bounds, as the Rust policy's within the same
    # tolerance (the runtime's tanh is not glibc's tanhf) and never outside the bounds.
    run = tmp_path / "run"
    subprocess.run([cartpole_bin, "train-pg", "--method", "sac", "--env", "pendulum", "--total-timesteps", "400",
                    "--seed", "0", "--out", run], check=True, capture_output=True, cwd=REPO)
    policy, obs, outputs, action = exported_run(run / "best", tmp_path / "onnx", cartpole_bin)
    want = policy.outputs(obs)
    assert outputs.shape == want.shape == (STATES, 2) and outputs.dtype == np.float32
    error = np.abs(outputs - want) / np.maximum(np.abs(want), 1.0)
    assert error.max() <= TOLERANCE, f"outputs off by {error.max():.3g} relative"
    acted = policy.act_continuous(obs).reshape(STATES, 1)
    assert action.shape == (STATES, 1) and action.dtype == np.float32
    # The action moves by at most half the range (4) per unit of tanh, which moves by at most as
    # much as the mean does.
    assert np.abs(action - acted).max() <= 2.0 * TOLERANCE, np.abs(action - acted).max()
    assert action.min() >= -2.0 and action.max() <= 2.0
