"""Training from Python with the project's own trainers: the DQN's populations of seeds
(``cartpole train-dqn --seeds``) and tabular Q-learning over many seeds.

Both run in Rust on threads of their own with the GIL released, report progress to a
callback or a progress bar, stop cleanly on Ctrl-C (every seed saves its checkpoints, then
``KeyboardInterrupt`` is raised), and return plain data::

    import pandas as pd
    import cartpole_rl

    result = cartpole_rl.train_dqn(task="cartpole", seeds=range(100), out="runs/study")
    seeds = pd.DataFrame(result["rows"])
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any, Callable, Mapping, Optional, Sequence, Union

import numpy as np

from . import _core

__all__ = ["train_a2c", "train_dqn", "train_ppo", "train_q", "train_reinforce", "train_sac", "train_td3"]

Seeds = Union[int, range, Sequence[int]]
Config = Union[None, str, "os.PathLike[str]", Mapping[str, Any]]

#: The numeric fields of an evaluation, as ``metrics.jsonl`` and ``checkpoint.json`` hold them.
EVALUATION_FIELDS = (
    "env_steps",
    "episodes",
    "gradient_steps",
    "wall_seconds",
    "mean",
    "std",
    "min",
    "max",
    "share_reaching_limit",
    "share_succeeded",
)


def train_dqn(
    task: Optional[str] = None,
    config: Config = None,
    seeds: Seeds = 0,
    out: Union[str, "os.PathLike[str]"] = "runs/dqn",
    *,
    overrides: Optional[Mapping[str, Any]] = None,
    total_timesteps: Optional[int] = None,
    threads: Optional[int] = None,
    population: Optional[int] = None,
    overwrite: bool = False,
    log: Union[None, str, Sequence[str]] = None,
    callback: Optional[Callable[[dict], Any]] = None,
    progress: Optional[bool] = None,
    progress_interval: float = 0.25,
) -> dict:
    """Trains a DQN at every seed, as ``cartpole train-dqn --seeds`` does, and returns its
    summary.

    Args:
        task: The task's ``--env`` name (``cartpole``, ``acrobot``, ``mountain-car``,
            ``cartpole-swingup``); by default the config's.
        config: A built-in config's name (``dqn``, ``dqn-acrobot``, ...), a TOML file, or a
            dict with the keys such a file holds (missing keys take their defaults). By default
            the task's shipped config.
        seeds: A ``range`` (or a list of consecutive seeds), or one seed as an ``int``.
        out: The folder; seed ``N`` writes ``out/seed-N/`` (``best/``, ``last/``,
            ``metrics.jsonl``, ``config.toml``), each resumable with
            ``cartpole train-dqn --resume``.
        overrides: Keys merged over the config, table by table (``{"learning_rate": 1e-3}``).
        total_timesteps: The environment-step budget, as ``--total-timesteps`` sets it.
        threads: Threads to train on (default: every core).
        population: Seeds per population (default: the seeds split evenly over the threads);
            the results do not depend on it.
        overwrite: Replace an earlier result in ``out``.
        log: Logs besides ``metrics.jsonl``, as ``--log`` takes them: ``"tensorboard"`` (an
            event file per run folder, for ``tensorboard --logdir out``), ``"csv"``
            (``progress.csv``), or both, as a list or comma-separated; Stable-Baselines3's
            scalar names.
        callback: Called on this thread with a dict per event: ``{"kind": "seed", "row": ...}``
            when a seed finishes, and every ``progress_interval`` seconds
            ``{"kind": "progress", "seeds_done", "seeds_total", "solved", "episodes",
            "env_steps", "elapsed", "finished"}``. An exception it raises stops the training
            (cleanly, as Ctrl-C does) and is raised.
        progress: Show a progress bar (``tqdm`` when it is installed, in a terminal or a
            notebook); by default only when standard error is a terminal or in a notebook.

    Returns:
        The command line's ``--json`` summary as a dict (``solved``, ``share_solved``,
        quartiles, the IQM of the steps to solve with its 95% interval, ...), with ``env``,
        ``config`` (every key) and ``out``; its ``rows`` hold one dict per seed (``seed``,
        ``solved``, ``env_steps`` to solve, ``best_mean``, ``interrupted``, ``error``, ...) with
        its run folder ``out``, ``episode_returns`` (a numpy array) and ``evaluations`` (a dict
        of numpy arrays, one per field of an evaluation). ``pandas.DataFrame(result["rows"])``
        is a table of the seeds.

    Raises:
        ValueError: A bad task, config, key or argument, with the command line's message.
        FileExistsError: ``out`` holds an earlier result and ``overwrite`` is not set.
        KeyboardInterrupt: Ctrl-C, once every seed has saved its ``last`` checkpoint.
    """
    overrides = dict(overrides or {})
    if total_timesteps is not None:
        overrides["total_timesteps"] = total_timesteps
    summary = _train(
        _core.train_dqn,
        task,
        config,
        seeds,
        out,
        overrides,
        threads,
        population,
        overwrite,
        log,
        callback,
        progress,
        progress_interval,
    )
    for row in summary["rows"]:
        row["evaluations"] = _columns(row["evaluations"])
    return summary


def train_q(
    task: Optional[str] = None,
    config: Config = None,
    seeds: Seeds = 0,
    out: Union[str, "os.PathLike[str]"] = "runs/q-learning",
    *,
    overrides: Optional[Mapping[str, Any]] = None,
    threads: Optional[int] = None,
    overwrite: bool = False,
    log: Union[None, str, Sequence[str]] = None,
    callback: Optional[Callable[[dict], Any]] = None,
    progress: Optional[bool] = None,
    progress_interval: float = 0.25,
) -> dict:
    """Trains tabular Q-learning at every seed, one seed per thread at a time, each exactly as
    ``cartpole train-q --seed N`` trains it, saving seed ``N``'s table as ``out/seed-N.json``.

    The arguments are :func:`train_dqn`'s (the configs are ``qlearning``,
    ``qlearning-acrobot``, ...); with ``log``, seed ``N``'s logs go to ``out/seed-N/``. A
    seed's training is not interrupted; Ctrl-C skips the seeds
    not yet started (their rows say ``interrupted``) and raises ``KeyboardInterrupt``.

    Returns:
        A dict with ``solved``, ``share_solved``, quartiles of the episodes and environment
        steps to solve over the solved seeds, ``env``, ``config`` and ``out``; its ``rows`` hold
        one dict per seed (``seed``, ``solved``, ``episodes_to_solve``, ``env_steps``,
        ``episodes``, ``steps``, ``best_q``, ...) with its file ``out`` and
        ``episode_returns`` and ``episode_lengths`` as numpy arrays.
    """
    summary = _train(
        _core.train_q,
        task,
        config,
        seeds,
        out,
        dict(overrides or {}),
        threads,
        None,
        overwrite,
        log,
        callback,
        progress,
        progress_interval,
    )
    for row in summary["rows"]:
        row["episode_lengths"] = np.asarray(row["episode_lengths"], dtype=np.int64)
    return summary


def train_ppo(
    task: Optional[str] = None,
    config: Config = None,
    seeds: Seeds = 0,
    out: Union[str, "os.PathLike[str]"] = "runs/ppo",
    *,
    overrides: Optional[Mapping[str, Any]] = None,
    total_timesteps: Optional[int] = None,
    threads: Optional[int] = None,
    population: Optional[int] = None,
    overwrite: bool = False,
    log: Union[None, str, Sequence[str]] = None,
    callback: Optional[Callable[[dict], Any]] = None,
    progress: Optional[bool] = None,
    progress_interval: float = 0.25,
) -> dict:
    """Trains PPO at every seed in populations, as ``cartpole train-pg --method ppo --seeds``
    does, and returns its summary.

    The arguments are :func:`train_dqn`'s (the configs are ``ppo``, ``ppo-acrobot``, ...; the
    ``log`` formats write SB3's PPO and A2C scalar names).

    Returns:
        The command line's ``--json`` summary as a dict (``solved``, quartiles, the IQM of the
        steps to solve with its 95% interval, ...), with ``env``, ``config`` (every key) and
        ``out``; its ``rows`` hold one dict per seed (``seed``, ``solved``, ``env_steps`` to
        solve, ``updates``, ``best_mean``, ``error``) with its run folder ``out``.
    """
    return _train_pg("ppo", task, config, seeds, out, overrides, total_timesteps, threads,
                     population, overwrite, log, callback, progress, progress_interval)


def train_a2c(
    task: Optional[str] = None,
    config: Config = None,
    seeds: Seeds = 0,
    out: Union[str, "os.PathLike[str]"] = "runs/a2c",
    *,
    overrides: Optional[Mapping[str, Any]] = None,
    total_timesteps: Optional[int] = None,
    threads: Optional[int] = None,
    population: Optional[int] = None,
    overwrite: bool = False,
    log: Union[None, str, Sequence[str]] = None,
    callback: Optional[Callable[[dict], Any]] = None,
    progress: Optional[bool] = None,
    progress_interval: float = 0.25,
) -> dict:
    """Trains A2C at every seed, as ``cartpole train-pg --method a2c --seeds`` does; the
    arguments and the result are :func:`train_ppo`'s (the config ``a2c`` by default)."""
    return _train_pg("a2c", task, config, seeds, out, overrides, total_timesteps, threads,
                     population, overwrite, log, callback, progress, progress_interval)


def train_reinforce(
    task: Optional[str] = None,
    config: Config = None,
    seeds: Seeds = 0,
    out: Union[str, "os.PathLike[str]"] = "runs/reinforce",
    *,
    overrides: Optional[Mapping[str, Any]] = None,
    total_timesteps: Optional[int] = None,
    threads: Optional[int] = None,
    population: Optional[int] = None,
    overwrite: bool = False,
    log: Union[None, str, Sequence[str]] = None,
    callback: Optional[Callable[[dict], Any]] = None,
    progress: Optional[bool] = None,
    progress_interval: float = 0.25,
) -> dict:
    """Trains REINFORCE with a learned baseline at every seed, as ``cartpole train-pg --method
    reinforce --seeds`` does; the arguments and the result are :func:`train_ppo`'s (the config
    ``reinforce`` by default)."""
    return _train_pg("reinforce", task, config, seeds, out, overrides, total_timesteps, threads,
                     population, overwrite, log, callback, progress, progress_interval)


def train_sac(
    task: Optional[str] = None,
    config: Config = None,
    seeds: Seeds = 0,
    out: Union[str, "os.PathLike[str]"] = "runs/sac",
    *,
    overrides: Optional[Mapping[str, Any]] = None,
    total_timesteps: Optional[int] = None,
    threads: Optional[int] = None,
    population: Optional[int] = None,
    overwrite: bool = False,
    log: Union[None, str, Sequence[str]] = None,
    callback: Optional[Callable[[dict], Any]] = None,
    progress: Optional[bool] = None,
    progress_interval: float = 0.25,
) -> dict:
    """Trains SAC at every seed, as ``cartpole train-pg --method sac --seeds`` does, on a task with
    a continuous action (``task="pendulum"`` reads the config ``sac-pendulum``); the arguments and
    the result are :func:`train_ppo`'s (the ``log`` formats write SB3's SAC scalar names)."""
    return _train_pg("sac", task, config, seeds, out, overrides, total_timesteps, threads,
                     population, overwrite, log, callback, progress, progress_interval)


def train_td3(
    task: Optional[str] = None,
    config: Config = None,
    seeds: Seeds = 0,
    out: Union[str, "os.PathLike[str]"] = "runs/td3",
    *,
    overrides: Optional[Mapping[str, Any]] = None,
    total_timesteps: Optional[int] = None,
    threads: Optional[int] = None,
    population: Optional[int] = None,
    overwrite: bool = False,
    log: Union[None, str, Sequence[str]] = None,
    callback: Optional[Callable[[dict], Any]] = None,
    progress: Optional[bool] = None,
    progress_interval: float = 0.25,
) -> dict:
    """Trains TD3 at every seed, as ``cartpole train-pg --method td3 --seeds`` does, on a task with
    a continuous action (``task="pendulum"`` reads the config ``td3-pendulum``); the arguments and
    the result are :func:`train_ppo`'s."""
    return _train_pg("td3", task, config, seeds, out, overrides, total_timesteps, threads,
                     population, overwrite, log, callback, progress, progress_interval)


def _train_pg(method, task, config, seeds, out, overrides, total_timesteps, threads, population,
              overwrite, log, callback, progress, progress_interval) -> dict:
    overrides = dict(overrides or {})
    if total_timesteps is not None:
        overrides["total_timesteps"] = total_timesteps

    def run(request: str, callback=None) -> str:
        return _core.train_pg(method, request, callback)

    return _train(run, task, config, seeds, out, overrides, threads, population, overwrite,
                  log, callback, progress, progress_interval)


def _train(
    run: Callable[..., str],
    task: Optional[str],
    config: Config,
    seeds: Seeds,
    out: Union[str, "os.PathLike[str]"],
    overrides: dict,
    threads: Optional[int],
    population: Optional[int],
    overwrite: bool,
    log: Union[None, str, Sequence[str]],
    callback: Optional[Callable[[dict], Any]],
    progress: Optional[bool],
    progress_interval: float,
) -> dict:
    request: dict = {
        "task": task,
        "config": None,
        "table": None,
        "overrides": None,
        "seeds": _seed_range(seeds),
        "out": os.fspath(out),
        "threads": _count("threads", threads),
        "population": _count("population", population),
        "overwrite": bool(overwrite),
        "log": _log_formats(log),
        "interval": float(progress_interval),
    }
    if isinstance(config, Mapping):
        request["table"] = _table("config", config)
    elif config is not None:
        if not isinstance(config, (str, os.PathLike)):
            raise TypeError(
                f"config must be a built-in config's name, a TOML file or a dict, not {type(config).__name__}"
            )
        request["config"] = os.fspath(config)
    if overrides:
        request["overrides"] = _table("overrides", overrides)
    show = _interactive() if progress is None else bool(progress)
    bar = _Progress() if show else None

    def report(event: dict) -> None:
        if bar is not None:
            bar.update(event)
        if callback is not None:
            callback(event)

    try:
        text = run(json.dumps(request), report if (bar or callback) else None)
    finally:
        if bar is not None:
            bar.close()
    summary = json.loads(text)
    for row in summary["rows"]:
        if "episode_returns" in row:
            row["episode_returns"] = np.asarray(row["episode_returns"], dtype=np.float64)
    return summary


def _log_formats(log: Union[None, str, Sequence[str]]) -> Optional[str]:
    """The formats as ``--log`` takes them, comma-separated."""
    if log is None or isinstance(log, str):
        return log
    if not all(isinstance(f, str) for f in log):
        raise TypeError(f"log is a format's name or a list of them (tensorboard, csv), not {log!r}")
    return ",".join(log)


def _seed_range(seeds: Seeds) -> str:
    """``START..END`` as ``--seeds`` takes it."""
    if isinstance(seeds, bool):
        raise TypeError("seeds must be an int, a range or a list of consecutive ints, not a bool")
    if isinstance(seeds, int):
        if seeds < 0:
            raise ValueError(f"seed {seeds} is negative; seeds are 0 or more")
        return f"{seeds}..{seeds + 1}"
    if isinstance(seeds, range):
        if seeds.step != 1:
            raise ValueError(f"seeds {seeds} skips seeds; give a range with step 1")
        if len(seeds) and seeds.start < 0:
            raise ValueError(f"seeds {seeds} start below 0; seeds are 0 or more")
        return f"{seeds.start}..{seeds.stop}"
    try:
        listed = [int(s) for s in seeds]
    except TypeError:
        raise TypeError(
            f"seeds must be an int, a range or a list of consecutive ints, not {type(seeds).__name__}"
        ) from None
    if not listed:
        raise ValueError("seeds is empty; give at least one seed")
    if listed != list(range(listed[0], listed[0] + len(listed))) or listed[0] < 0:
        raise ValueError(
            f"seeds {listed[:4]}{'...' if len(listed) > 4 else ''} are not consecutive seeds from 0 up; give range(START, END)"
        )
    return f"{listed[0]}..{listed[-1] + 1}"


def _count(name: str, value: Optional[int]) -> Optional[int]:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an int, not {type(value).__name__}")
    if value < 1:
        raise ValueError(f"{name} must be at least 1")
    return value


def _table(what: str, table: Mapping[str, Any], prefix: str = "") -> dict:
    """A plain copy of a config dict, refusing what TOML cannot hold."""
    copy = {}
    for key, value in table.items():
        if not isinstance(key, str):
            raise TypeError(f"{what} keys are strings, not {key!r}")
        name = f"{prefix}{key}"
        if value is None:
            raise ValueError(f"{what} key '{name}' is None; leave it out to take its default")
        if isinstance(value, Mapping):
            value = _table(what, value, f"{name}.")
        elif isinstance(value, np.generic):
            value = value.item()
        elif isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, tuple):
            value = list(value)
        copy[key] = value
    return copy


def _columns(evaluations: list) -> dict:
    """A run's evaluations as one numpy array per field (``share_succeeded`` NaN where the task
    has no measure of success)."""
    columns = {}
    for field in EVALUATION_FIELDS:
        values = [e.get(field) for e in evaluations]
        if field in ("env_steps", "episodes", "gradient_steps"):
            columns[field] = np.asarray(values, dtype=np.int64)
        else:
            columns[field] = np.asarray(
                [np.nan if v is None else v for v in values], dtype=np.float64
            )
    return columns


def _interactive() -> bool:
    if "ipykernel" in sys.modules:
        return True
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class _Progress:
    """A bar over the seeds (over the environment steps when there is one seed): tqdm's when
    it is installed, else a line on standard error."""

    def __init__(self) -> None:
        self._bar: Any = None
        self._text = False

    def update(self, event: dict) -> None:
        if event["kind"] != "progress":
            return
        one = event["seeds_total"] == 1
        position = event["env_steps"] if one else event["seeds_done"]
        note = (
            f"episode {event['episodes']}"
            if one
            else f"solved {event['solved']}, env steps {event['env_steps']}"
        )
        if self._bar is None and not self._text:
            try:
                from tqdm.auto import tqdm
            except ImportError:
                self._text = True
            else:
                self._bar = tqdm(
                    total=None if one else event["seeds_total"], unit="step" if one else "seed"
                )
        if self._bar is not None:
            self._bar.n = position
            self._bar.set_postfix_str(note, refresh=False)
            self._bar.refresh()
        else:
            total = "" if one else f"/{event['seeds_total']}"
            what = "steps" if one else "seeds"
            sys.stderr.write(f"\r{what} {position}{total}, {note}, {event['elapsed']:.1f} s")
            sys.stderr.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self._text:
            sys.stderr.write("\n")
            sys.stderr.flush()
