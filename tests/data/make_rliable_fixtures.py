"""Writes tests/data/rliable_fixtures.json: rliable's aggregate estimates and their stratified
bootstrap intervals on score sets drawn here (several shapes, ties, a single task, equal runs),
which tests/rliable.rs compares with src/stats/aggregate.rs.

Made with rliable 1.2.0 (and the numpy, scipy and arch versions recorded in the file):
    python3 -m venv venv && venv/bin/pip install rliable==1.2.0 "pandas<3"
(arch 7.2, which rliable uses, does not import with pandas 3.)
    venv/bin/python tests/data/make_rliable_fixtures.py
"""
import json
from importlib.metadata import version
from pathlib import Path

import numpy as np
from rliable import library as rly
from rliable import metrics

OUT = Path(__file__).parent / "rliable_fixtures.json"
GAMMA = 1.0
REPS = 50_000
SMALL_REPS = 10_000  # for the probability of improvement and profiles, slower in rliable


def aggregates(scores):
    return np.array([
        metrics.aggregate_mean(scores),
        metrics.aggregate_median(scores),
        metrics.aggregate_iqm(scores),
        metrics.aggregate_optimality_gap(scores, GAMMA),
    ])


def main():
    draw = np.random.default_rng(2021)
    sets = {
        "uniform 10x4": draw.uniform(0, 1.2, (10, 4)),
        "single task 5x1": draw.uniform(-1, 1, (5, 1)),
        "ties 20x3": draw.integers(0, 5, (20, 3)).astype(float) / 4,
        "equal runs 4x2": np.tile(np.array([[0.3, 0.8]]), (4, 1)),
        "normal 100x4": draw.normal(0.7, 0.3, (100, 4)),
        "one run 1x3": draw.uniform(0, 1, (1, 3)),
    }
    out = {
        "versions": {p: version(p) for p in ["rliable", "numpy", "scipy", "arch"]},
        "gamma": GAMMA,
        "reps": REPS,
        "small_reps": SMALL_REPS,
        "aggregates": [],
        "improvement": [],
        "profiles": [],
    }
    for i, (name, scores) in enumerate(sets.items()):
        np.random.seed(i)  # rliable's bootstrap draws from NumPy's global generator
        points, intervals = rly.get_interval_estimates({name: scores}, aggregates, reps=REPS)
        out["aggregates"].append({
            "name": name,
            "scores": scores.tolist(),
            "point": points[name].tolist(),
            "low": intervals[name][0].tolist(),
            "high": intervals[name][1].tolist(),
        })
    pairs = {
        "10x4 over 15x4": (draw.uniform(0.2, 1.2, (10, 4)), draw.uniform(0, 1, (15, 4))),
        "ties 12x2 over 12x2": (
            draw.integers(0, 4, (12, 2)).astype(float),
            draw.integers(0, 4, (12, 2)).astype(float),
        ),
        "equal": (sets["uniform 10x4"], sets["uniform 10x4"]),
    }
    for i, (name, (x, y)) in enumerate(pairs.items()):
        np.random.seed(100 + i)
        points, intervals = rly.get_interval_estimates(
            {name: [x, y]},
            lambda a, b: np.array([metrics.probability_of_improvement(a, b)]),
            reps=SMALL_REPS,
        )
        out["improvement"].append({
            "name": name,
            "x": x.tolist(),
            "y": y.tolist(),
            "point": float(points[name][0]),
            "low": float(intervals[name][0][0]),
            "high": float(intervals[name][1][0]),
        })
    thresholds = np.linspace(0.0, 1.2, 13)
    for i, name in enumerate(["uniform 10x4", "normal 100x4"]):
        np.random.seed(200 + i)
        profiles, bands = rly.create_performance_profile({name: sets[name]}, thresholds, reps=SMALL_REPS)
        out["profiles"].append({
            "name": name,
            "scores": sets[name].tolist(),
            "thresholds": thresholds.tolist(),
            "point": profiles[name].tolist(),
            "low": bands[name][0].tolist(),
            "high": bands[name][1].tolist(),
        })
    OUT.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
