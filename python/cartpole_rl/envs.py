"""Gymnasium environments over the project's Rust tasks.

`CartPoleRLEnv` is one environment of a task and follows Gymnasium's `Env` API; its physics,
start states and generator are the Rust crate's, which match the reference implementations bit
for bit. `CartPoleRLVectorEnv` is N lanes of the batched task behind Gymnasium's `VectorEnv` API
with its default next-step autoreset; Rust writes each step's results straight into NumPy
arrays.
"""

from __future__ import annotations

import json
import secrets
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core

__all__ = ["TaskSpec", "TASKS", "CartPoleRLEnv", "CartPoleRLVectorEnv"]

_F32_MAX = np.finfo(np.float32).max


@dataclass(frozen=True)
class TaskSpec:
    """How one of the project's tasks appears in Gymnasium."""

    #: The project's name for it (`--env`), which the Rust core knows it by.
    task: str
    #: Its id here, under the `cartpole_rl/` namespace.
    env_id: str
    #: The reference's own id.
    reference_id: str
    #: The registration's step limit (the reference's).
    max_episode_steps: int
    #: The reference's reward threshold.
    reward_threshold: float | None
    #: The reference's `metadata["render_fps"]`.
    render_fps: int
    #: Whether the reference env truncates by itself (the swing-up counts its own steps); the
    #: others leave it to Gymnasium's `TimeLimit`, and so does the env here.
    truncates_itself: bool
    #: Whether the action is the reference's continuous one (else the discrete actions: for a
    #: task whose reference is continuous, its bounds and 0).
    continuous: bool = False
    #: Whether the reference's reward is a NumPy float64 rather than a Python float (Pendulum
    #: computes it with NumPy scalars).
    numpy_reward: bool = False


TASKS: dict[str, TaskSpec] = {
    spec.env_id: spec
    for spec in [
        TaskSpec("cartpole", "cartpole_rl/CartPole-v1", "CartPole-v1", 500, 475.0, 50, False),
        TaskSpec("acrobot", "cartpole_rl/Acrobot-v1", "Acrobot-v1", 500, -100.0, 15, False),
        TaskSpec("mountain-car", "cartpole_rl/MountainCar-v0", "MountainCar-v0", 200, -110.0, 30, False),
        TaskSpec(
            "cartpole-swingup",
            "cartpole_rl/CartPoleSwingUp-v0",
            "CartPoleSwingUp-v0",
            1000,
            None,
            50,
            True,
            continuous=True,
        ),
        TaskSpec(
            "pendulum", "cartpole_rl/Pendulum-v1", "Pendulum-v1", 200, None, 30, False, continuous=True, numpy_reward=True
        ),
        TaskSpec(
            "mountain-car-continuous",
            "cartpole_rl/MountainCarContinuous-v0",
            "MountainCarContinuous-v0",
            999,
            90.0,
            30,
            False,
            continuous=True,
        ),
        # The learners' form of the continuous tasks: three actions, the bounds and 0 (the
        # swing-up's -1, 0 and +1 times force_mag), which the project's discrete policies
        # choose among.
        TaskSpec(
            "cartpole-swingup",
            "cartpole_rl/CartPoleSwingUpDiscrete-v0",
            "CartPoleSwingUp-v0",
            1000,
            None,
            50,
            True,
        ),
        TaskSpec("pendulum", "cartpole_rl/PendulumDiscrete-v1", "Pendulum-v1", 200, None, 30, False, numpy_reward=True),
        TaskSpec(
            "mountain-car-continuous",
            "cartpole_rl/MountainCarContinuousDiscrete-v0",
            "MountainCarContinuous-v0",
            999,
            90.0,
            30,
            False,
        ),
    ]
}


def _spec_of(task: str, continuous: bool) -> TaskSpec:
    for spec in TASKS.values():
        if spec.task == task and spec.continuous == continuous:
            return spec
    if any(spec.task == task for spec in TASKS.values()):
        continuous_tasks = ", ".join(sorted({s.task for s in TASKS.values() if s.continuous}))
        raise ValueError(
            f"{task} has discrete actions only; the tasks with a continuous action are {continuous_tasks}"
        )
    names = sorted({s.task for s in TASKS.values()})
    raise ValueError(f"unknown task {task!r}; the tasks are: {', '.join(names)}")


def _observation_space(task: str, p: dict[str, Any]) -> spaces.Box:
    """The reference's observation space for parameters `p`, built as the reference builds it."""
    if task == "cartpole":
        high = np.array(
            [p["x_threshold"] * 2, np.inf, p["theta_threshold_radians"] * 2, np.inf],
            dtype=np.float32,
        )
        return spaces.Box(-high, high, dtype=np.float32)
    if task == "acrobot":
        high = np.array([1.0, 1.0, 1.0, 1.0, p["max_vel_1"], p["max_vel_2"]], dtype=np.float32)
        return spaces.Box(low=-high, high=high, dtype=np.float32)
    if task == "mountain-car":
        low = np.array([p["min_position"], -p["max_speed"]], dtype=np.float32)
        high = np.array([p["max_position"], p["max_speed"]], dtype=np.float32)
        return spaces.Box(low, high, dtype=np.float32)
    if task == "cartpole-swingup":
        high = np.array([p["x_threshold"] * 2, _F32_MAX, np.pi * 2, _F32_MAX], dtype=np.float32)
        return spaces.Box(low=-high, high=high, dtype=np.float32)
    if task == "pendulum":
        high = np.array([1.0, 1.0, p["max_speed"]], dtype=np.float32)
        return spaces.Box(low=-high, high=high, dtype=np.float32)
    if task == "mountain-car-continuous":
        low = np.array([p["min_position"], -p["max_speed"]], dtype=np.float32)
        high = np.array([p["max_position"], p["max_speed"]], dtype=np.float32)
        return spaces.Box(low=low, high=high, dtype=np.float32)
    raise ValueError(f"no observation space for task {task!r}")


def _continuous_bounds(task: str, p: dict[str, Any]) -> tuple[float, float]:
    """The reference's continuous action's bounds for parameters `p`."""
    if task == "pendulum":
        return -p["max_torque"], p["max_torque"]
    if task == "mountain-car-continuous":
        return p["min_action"], p["max_action"]
    return -1.0, 1.0


def _action_space(spec: TaskSpec, actions: int, p: dict[str, Any]) -> spaces.Space:
    if spec.continuous:
        low, high = _continuous_bounds(spec.task, p)
        return spaces.Box(low=low, high=high, shape=(1,), dtype=np.float32)
    return spaces.Discrete(actions)


_ACTIONS = {t["name"]: t["actions"] for t in _core.tasks()}
_START_BOUNDS = {t["name"]: t["start_bounds"] for t in _core.tasks()}
_START_OPTIONS = {t["name"]: t["start_options"] for t in _core.tasks()}


def _core_params(spec: TaskSpec, params: dict[str, Any]) -> dict[str, Any]:
    """The Rust task's parameters: the given ones, and no step limit of its own where the
    reference leaves truncation to `TimeLimit`."""
    params = dict(params)
    if not spec.truncates_itself:
        if "max_episode_steps" in params:
            raise ValueError(
                f"{spec.env_id} is truncated by gymnasium.make's TimeLimit, as {spec.reference_id} is; "
                f"pass max_episode_steps to gymnasium.make instead of as a parameter"
            )
        params["max_episode_steps"] = None
    return params


def _start_bounds(task: str, options: dict[str, Any] | None) -> tuple[float, float] | None:
    """The two start options that reset `options` ask for, parsed as the reference parses them
    (`low` and `high` for Gymnasium's CartPole, Acrobot and mountain cars, `x_init` and
    `y_init` for Pendulum), or None for the usual start."""
    defaults = _START_BOUNDS[task]
    allowed = tuple(_START_OPTIONS[task]) if defaults is not None else ()
    unknown = sorted(set(options or {}) - set(allowed))
    if unknown:
        raise ValueError(
            f"reset options {unknown} are not supported by {task} (supported: {list(allowed) or 'none'})"
        )
    if not options:
        return None
    from gymnasium.envs.classic_control import utils

    if allowed == ("low", "high"):
        return utils.maybe_parse_reset_bounds(options, *defaults)
    # Pendulum's: each option a number (verify_number_and_cast), its default where absent.
    return tuple(float(utils.verify_number_and_cast(options.get(name, d))) for name, d in zip(allowed, defaults))


def _check_seed(seed: Any) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"a seed is an int, not {type(seed).__name__}")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed {seed} is outside 0 to 2**64 - 1")
    return int(seed)


def _pcg64(state: int, inc: int) -> dict[str, Any]:
    return {
        "bit_generator": "PCG64",
        "state": {"state": state, "inc": inc},
        "has_uint32": 0,
        "uinteger": 0,
    }


class CartPoleRLEnv(gym.Env):
    """One environment of a task, exact to its reference.

    `task` is the project's name (`cartpole`, `acrobot`, `mountain-car`, `cartpole-swingup`,
    `pendulum`, `mountain-car-continuous`); `continuous` takes the reference's continuous
    action where it has one, instead of the three discrete ones;
    other keyword arguments set the task's parameters by their reference names (`gravity`,
    `force_mag`, ...). `render_mode` is `"rgb_array"` (the picture `cartpole evaluate
    --animate` draws) or `"ansi"` (the text of `--render`).

    Its `np_random` is the task's own generator (NumPy's PCG64, in the state the reference's
    would be in); setting it to a PCG64 generator makes the task draw from that state.
    """

    # What gymnasium.make checks a render mode against; each instance sets its task's fps.
    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 50}

    def __init__(
        self,
        task: str = "cartpole",
        render_mode: str | None = None,
        continuous: bool = False,
        **params: Any,
    ):
        spec = _spec_of(task, continuous)
        self._adopt(spec, _core.Env(task, _core_params(spec, params)))
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported; use one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        #: Whether the task's generator has been seeded (by a reset, or from entropy).
        self._seeded = False

    def _adopt(self, spec: TaskSpec, core: Any) -> None:
        """Takes `core` as the task; what follows from it (parameters, spaces) is built when
        first asked for."""
        self.spec_info = spec
        self._core = core
        self._continuous = spec.continuous
        self.metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": spec.render_fps}
        self._parameters: dict[str, Any] | None = None
        #: The observation and action spaces, and whether each is the one built here.
        self._spaces: list[spaces.Space | None] = [None, None]
        self._built = [True, True]

    @property
    def parameters(self) -> dict[str, Any]:
        """The task's parameters, by their reference names."""
        if self._parameters is None:
            self._parameters = json.loads(self._core.parameters)
        return self._parameters

    def _space(self, i: int) -> spaces.Space:
        if self._spaces[i] is None:
            task = self.spec_info.task
            self._spaces[i] = (
                _observation_space(task, self.parameters)
                if i == 0
                else _action_space(self.spec_info, _ACTIONS[task], self.parameters)
            )
        return self._spaces[i]

    def _set_space(self, i: int, space: spaces.Space) -> None:
        self._spaces[i] = space
        self._built[i] = False

    observation_space = property(
        lambda self: self._space(0),
        lambda self, space: self._set_space(0, space),
        doc="The reference's observation space for the task's parameters.",
    )
    action_space = property(
        lambda self: self._space(1),
        lambda self, space: self._set_space(1, space),
        doc="The reference's action space (or the three actions of a continuous task's discrete twin).",
    )

    def __getstate__(self) -> dict[str, Any]:
        # What the core determines is left out and rebuilt: the task's spec, parameters and
        # metadata, the spaces built here and never seeded, and the NumPy generator, whose
        # state is always the core's (it is set from the core whenever it is handed out).
        state = self.__dict__.copy()
        state["spec_info"] = (self.spec_info.task, self._continuous)
        for name in ("metadata", "_parameters", "_np_random"):
            state.pop(name, None)
        state["_spaces"] = [
            None if built and (space is None or space._np_random is None) else space
            for space, built in zip(self._spaces, self._built)
        ]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        task, continuous = state.pop("spec_info")
        kept = state.pop("_spaces")
        self.__dict__.update(state)
        self._adopt(_spec_of(task, continuous), state["_core"])
        self._spaces = kept
        self._built = state["_built"]
        self._np_random = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        seed = _check_seed(seed)
        bounds = _start_bounds(self.spec_info.task, options)
        if seed is None and not self._seeded:
            # Never seeded: a fresh seed, as Gymnasium seeds from entropy.
            seed = secrets.randbits(64)
        if seed is not None:
            super().reset(seed=seed)
        obs = self._core.reset(seed, bounds)
        self._seeded = True
        self._pull_rng()
        return obs, {}

    def step(self, action):
        if self._continuous:
            action = np.asarray(action, dtype=np.float32)
            if action.shape != (1,) or not np.isfinite(action[0]):
                low, high = _continuous_bounds(self.spec_info.task, self.parameters)
                raise ValueError(
                    f"the action is one finite number in [{low:g}, {high:g}] of shape (1,), not {action!r}"
                )
            action = float(action[0])
        elif not isinstance(action, (int, np.integer)) or isinstance(action, bool):
            if isinstance(action, np.ndarray) and action.shape == () and action.dtype.kind in "iu":
                action = int(action)
            else:
                raise TypeError(
                    f"the action is an int in 0..{self.action_space.n - 1}, not {type(action).__name__} {action!r}"
                )
        try:
            # Looked up on each step, not kept as a bound method: copy.deepcopy copies no bound
            # method of an extension type, so a copy would step the original's core.
            step = self._core.step_continuous if self._continuous else self._core.step
            obs, reward, terminated, truncated = step(action)
        except RuntimeError as e:
            raise gym.error.ResetNeeded(str(e)) from None
        if self.spec_info.numpy_reward:
            reward = np.float64(reward)
        return obs, reward, terminated, truncated, {}

    def render(self):
        if self.render_mode == "rgb_array":
            return self._core.render_rgb()
        if self.render_mode == "ansi":
            return self._core.render_text()
        return None

    @property
    def state(self) -> np.ndarray:
        """The exact state (float64), as the reference's `state` holds it."""
        return self._core.state

    def _pull_rng(self) -> None:
        if self._np_random is None:
            self._np_random = np.random.Generator(np.random.PCG64())
        self._np_random.bit_generator.state = _pcg64(*self._core.rng_state())

    @property
    def np_random(self) -> np.random.Generator:
        if not self._seeded:
            # Never seeded: as Gymnasium, a generator from entropy, which the task then uses.
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random()
            state = self._np_random.bit_generator.state["state"]
            self._core.set_rng_state(state["state"], state["inc"])
            self._seeded = True
        self._pull_rng()
        return self._np_random

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        state = value.bit_generator.state
        if state.get("bit_generator") != "PCG64" or state.get("has_uint32"):
            raise ValueError(
                "the task's generator is NumPy's PCG64; set a Generator(PCG64(...)) with no buffered 32-bit value"
            )
        self._core.set_rng_state(state["state"]["state"], state["state"]["inc"])
        self._np_random = value
        self._np_random_seed = -1
        self._seeded = True


class CartPoleRLVectorEnv(VectorEnv):
    """`num_envs` lanes of one task, stepped in Rust (continuous actions too, of shape
    ``(num_envs, 1)``).

    Seeds follow Gymnasium's `SyncVectorEnv`: `reset(seed=s)` seeds lane `i` with `s + i`, a
    list gives each lane its seed, and `None` continues each lane's generator. Autoreset is
    Gymnasium's default (next step): the step after a lane's episode ends resets it, ignores
    its action and reports reward 0, not terminated, not truncated. With `copy=False` every
    step returns the same arrays, refilled in place (faster; copy what you keep). The lanes
    are stepped in parallel on `threads` threads (default: one per core; each thread's share at
    least 2,048 lanes); the results do not depend on it.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        task: str = "cartpole",
        num_envs: int = 1,
        copy: bool = True,
        continuous: bool = False,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        threads: int | None = None,
        **params: Any,
    ):
        if render_mode is not None:
            raise ValueError("the vector env does not render; render a single CartPoleRLEnv")
        spec = _spec_of(task, continuous)
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a whole number of at least 1, not {num_envs!r}")
        params = dict(params)
        if not spec.truncates_itself:
            params.setdefault("max_episode_steps", max_episode_steps or spec.max_episode_steps)
        elif max_episode_steps is not None:
            # The reference counts its own steps under TimeLimit's: whichever ends first.
            limit = min(int(max_episode_steps), int(params.get("time_limit", spec.max_episode_steps)))
            params["time_limit"] = limit
        self._core = _core.VecEnv(task, int(num_envs), params, threads)
        self.parameters = json.loads(self._core.parameters)
        self.spec_info = spec
        self._continuous = continuous
        self.num_envs = int(num_envs)
        self.copy = copy
        self.metadata = {
            "autoreset_mode": AutoresetMode.NEXT_STEP,
            "render_modes": [],
            "render_fps": spec.render_fps,
        }
        self.render_mode = None
        self.single_observation_space = _observation_space(task, self.parameters)
        self.single_action_space = _action_space(spec, _ACTIONS[task], self.parameters)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._buffers()

    def _buffers(self) -> None:
        n, width = self.num_envs, self.single_observation_space.shape[0]
        self._obs = np.zeros((n, width), dtype=np.float32)
        self._rewards = np.zeros(n, dtype=np.float64)
        self._terminated = np.zeros(n, dtype=np.bool_)
        self._truncated = np.zeros(n, dtype=np.bool_)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"If seeds are passed as a list the length must match num_envs={self.num_envs} but got length={len(seeds)}."
                )
        seeds = [_check_seed(s) for s in seeds]
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        bounds = _start_bounds(self.spec_info.task, options)
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        if mask is not None:
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise TypeError(f"`options['reset_mask']` must be a numpy bool array of shape ({self.num_envs},)")
            if not mask.any():
                raise ValueError("`options['reset_mask']` must select at least one lane")
            if self.copy:
                self._obs = self._obs.copy()  # the last step returned this array
            self._core.reset(seeds, self._obs, mask.tolist(), bounds)
        else:
            self._buffers()
            self._core.reset(seeds, self._obs, None, bounds)
        return (self._obs.copy() if self.copy else self._obs), {}

    def step(self, actions):
        if self._continuous:
            # One continuous action per lane, shaped (num_envs, 1) as the batched Box is; cast
            # to float32, the Box's type.
            actions = np.asarray(actions, dtype=np.float32)
            if actions.shape not in ((self.num_envs, 1), (self.num_envs,)):
                raise ValueError(f"actions must have shape ({self.num_envs}, 1), not {actions.shape}")
            actions = np.ascontiguousarray(actions.reshape(self.num_envs))
            step = self._core.step_continuous
        else:
            actions = np.ascontiguousarray(actions, dtype=np.int64)
            if actions.shape != (self.num_envs,):
                raise ValueError(f"actions must have shape ({self.num_envs},), not {actions.shape}")
            step = self._core.step
        if self.copy:
            obs = np.empty_like(self._obs)
            rewards = np.empty_like(self._rewards)
            terminated = np.empty_like(self._terminated)
            truncated = np.empty_like(self._truncated)
            # A masked reset keeps the other lanes' observations: it starts from these.
            self._obs = obs
        else:
            obs, rewards, terminated, truncated = self._obs, self._rewards, self._terminated, self._truncated
        try:
            step(actions, obs, rewards, terminated, truncated)
        except RuntimeError as e:
            raise gym.error.ResetNeeded(str(e)) from None
        return obs, rewards, terminated, truncated, {}

    def state(self, lane: int) -> np.ndarray:
        """Lane `lane`'s exact state (float64)."""
        return self._core.state(lane)
