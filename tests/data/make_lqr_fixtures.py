#!/usr/bin/env python3
"""Writes tests/data/lqr_fixtures.json: discrete-time LQR gains of CartPole's linearised Euler
step, solved by SciPy's `solve_discrete_are`, for the project's own Riccati iteration
(src/control/mod.rs) to be checked against.

The linearisation is the analytic one of Gymnasium's Euler step around the upright pole at
rest: A = I + tau A_c, B = tau B_c, with M the total mass, ml = masspole * length and
L = length (4/3 - masspole / M):

    theta_ddot = (g theta - F / M) / L,   x_ddot = F / M - (ml / M) theta_ddot

and K = (R + B'PB)^-1 B'PA for the P that SciPy returns.

    python3 -m venv /tmp/v && /tmp/v/bin/pip install numpy==2.4.6 scipy==1.17.1
    /tmp/v/bin/python tests/data/make_lqr_fixtures.py
"""

import json
from pathlib import Path

import numpy as np
import scipy
from scipy.linalg import solve_discrete_are


def linearised(g=9.8, masscart=1.0, masspole=0.1, length=0.5, tau=0.02):
    M = masscart + masspole
    ml = masspole * length
    L = length * (4.0 / 3.0 - masspole / M)
    # d theta_ddot / d theta, d theta_ddot / dF; x_ddot from theta_ddot.
    th_th, th_f = g / L, -1.0 / (M * L)
    x_th, x_f = -(ml / M) * th_th, 1.0 / M - (ml / M) * th_f
    Ac = np.array([[0, 1, 0, 0], [0, 0, x_th, 0], [0, 0, 0, 1], [0, 0, th_th, 0]], dtype=float)
    Bc = np.array([0, x_f, 0, th_f], dtype=float)
    return np.eye(4) + tau * Ac, tau * Bc


def main():
    cases = []
    for params, q, r in [
        ({}, [1, 1, 10, 1], 0.1),
        ({}, [1, 1, 1, 1], 1.0),
        ({"length": 2.0}, [1, 1, 10, 1], 0.1),
        ({"length": 0.25, "masspole": 0.3}, [5, 1, 20, 2], 0.01),
        ({"masscart": 3.0, "tau": 0.01}, [1, 0.5, 10, 1], 0.5),
    ]:
        A, B = linearised(**params)
        Q, R = np.diag(q).astype(float), np.array([[r]])
        P = solve_discrete_are(A, B[:, None], Q, R)
        K = np.linalg.solve(R + B[None, :] @ P @ B[:, None], B[None, :] @ P @ A)[0]
        cases.append({"params": params, "a": A.tolist(), "b": B.tolist(), "q": q, "r": r,
                      "gain": K.tolist()})
    out = Path(__file__).with_name("lqr_fixtures.json")
    out.write_text(json.dumps({"numpy": np.__version__, "scipy": scipy.__version__, "cases": cases}, indent=1) + "\n")
    print(f"wrote {out}: {len(cases)} gains")


if __name__ == "__main__":
    main()
