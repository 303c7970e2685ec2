"""Writes tests/data/normal_fixtures.json: NumPy's `Generator.standard_normal` on 10 million
draws (2 million from each of five seeds), which tests/normal_sampler.rs compares with
`cartpole_rl::rng::standard_normal` draw for draw through a SHA-256 digest of the draws'
bytes, and value for value on every draw of the ziggurat's tail branch (about 1 in 3,900).

A draw came from the tail branch exactly when its magnitude is at least the ziggurat's R
(3.6541528853610088): the other branches return values below it.

    python3 -m venv venv && venv/bin/pip install numpy
    venv/bin/python tests/data/make_normal_fixtures.py
"""
import hashlib
import json
from importlib.metadata import version
from pathlib import Path

import numpy as np

OUT = Path(__file__).parent / "normal_fixtures.json"
SEEDS = [0, 1, 42, 2**32 + 5, 2**64 - 1]
DRAWS = 2_000_000
R = 3.6541528853610087963519472518


def main():
    cases = []
    for seed in SEEDS:
        x = np.random.default_rng(seed).standard_normal(DRAWS)
        tail = np.abs(x) >= R
        cases.append({
            "seed": seed,
            "draws": DRAWS,
            "sha256": hashlib.sha256(x.astype("<f8").tobytes()).hexdigest(),
            "first": x[:4].tolist(),
            "tail_indices": np.flatnonzero(tail).tolist(),
            "tail_values": x[tail].tolist(),
        })
    out = {"numpy": version("numpy"), "r": R, "cases": cases}
    OUT.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{sum(len(c['tail_values']) for c in cases)} tail draws of {DRAWS * len(SEEDS)}")


if __name__ == "__main__":
    main()
