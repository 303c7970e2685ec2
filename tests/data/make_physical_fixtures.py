#!/usr/bin/env python3
"""Writes tests/data/physical_fixtures.json: the physical cart-pole (`cartpole-physical`,
src/tasks/physical.rs) computed by an independent implementation.

Where the Rust model uses the closed-form accelerations of Florian (2007), this script writes the
Newton-Euler equations of the cart and the pole as they are and solves them as a linear system
in the unknowns (x_ddot, theta_ddot, H, V) (the pivot's horizontal and vertical forces on the
pole) with NumPy, choosing the sign of the cart's Coulomb friction as Florian does (assume the
normal force N_c > 0, solve again if it is not). The pole is a body of inertia I about its centre
of mass at distance l from the pivot; theta is positive clockwise (the pole leaning towards +x),
as in Gymnasium's CartPole:

    pole, horizontal:  m (x_ddot + l theta_ddot cos - l theta_dot^2 sin) = H
    pole, vertical:    m (-l theta_ddot sin - l theta_dot^2 cos) = V - m g
    pole, rotation:    I theta_ddot = l sin V - l cos H - mu_p theta_dot
    cart, horizontal:  M_i x_ddot = F - H - mu_c sgn(N_c x_dot) N_c,  N_c = M_w g + V

(M_i: the cart's inertia with the motor rotor's; M_w: the cart's mass).

The friction's sign: assume N_c > 0 and solve; if N_c < 0, assume N_c < 0 and solve again. If
that N_c is positive, neither sign is consistent (Coulomb friction this large at this angle has
no solution: Painleve's paradox, not sticking), and the instant is solved without the Coulomb
term. Each case records which of the three it was (`rule`: `assumed`, `resolved`, `painleve`).
Half of the cases are of the rig's range, Coulomb friction up to 1 and the pole within 12
degrees, where every case must be consistent.

The episodes are stepped by code of this script's own, written from the docs of
src/tasks/physical.rs and not from its step: the plant as a derivative of the state vector
integrated by a generic semi-implicit Euler routine, the armature voltage as the closed-form
response of a first-order lag from the control step's start, the delay as a queue and the
encoders as a class of their own. tests/physical.rs compares it with the Rust step within a
tolerance (1e-9, relative to 1 + |value|) that covers the two codes' different rounding.
Random draws use NumPy's default_rng, which the project reproduces bit for bit.

    python3 -m venv /tmp/v && /tmp/v/bin/pip install numpy==2.4.6
    /tmp/v/bin/python tests/data/make_physical_fixtures.py
"""

import json
import math
from pathlib import Path

import numpy as np

IP02 = dict(
    gravity=9.81, masscart=0.57, masspole=0.230, length=0.3302, pole_inertia=7.88e-3,
    pole_friction=0.0024, cart_friction=0.0, cart_damping=4.3, motor_inertia=3.90e-7,
    gear_ratio=3.71, pinion_radius=6.35e-3, torque_constant=7.68e-3, back_emf_constant=7.68e-3,
    armature_resistance=2.6, voltage=6.0, actuator_lag=0.18e-3 / 2.6, delay_steps=1,
    x_resolution=2 * math.pi * 6.35e-3 / 4096, theta_resolution=2 * math.pi / 4096,
    x_noise=0.0, theta_noise=0.0, velocity_from_encoders=True, tau=0.02, substeps=10,
    integrator="semi-implicit-euler",
)


def sgn(v):
    v = float(v)
    return (v > 0) - (v < 0)


def accelerations(p, s, force):
    """(x_ddot, theta_ddot, N_c, rule) in state `s` with `force` on the cart."""
    x, x_dot, theta, theta_dot = s
    m, l, g, I = p["masspole"], p["length"], p["gravity"], p["pole_inertia"]
    Mi = p["masscart"] + p["gear_ratio"] ** 2 * p["motor_inertia"] / p["pinion_radius"] ** 2
    Mw = p["masscart"]
    mu, mup = p["cart_friction"], p["pole_friction"]
    sin, cos = math.sin(theta), math.cos(theta)

    def solve(normal_sign):
        k = mu * normal_sign * sgn(x_dot)
        # Unknowns: x_ddot, theta_ddot, H, V.
        A = np.array([
            [m, m * l * cos, -1.0, 0.0],
            [0.0, m * l * sin, 0.0, 1.0],
            [0.0, I, l * cos, -l * sin],
            [Mi, 0.0, 1.0, k],
        ])
        b = np.array([
            m * l * theta_dot ** 2 * sin,
            m * g - m * l * theta_dot ** 2 * cos,
            -mup * theta_dot,
            force - k * Mw * g,
        ])
        x_acc, theta_acc, _, V = np.linalg.solve(A, b)
        return [float(x_acc), float(theta_acc), float(Mw * g + V)]

    r = solve(1.0)
    if mu == 0.0 or r[2] >= 0.0:
        return r + ["assumed"]
    r = solve(-1.0)
    if r[2] <= 0.0:
        return r + ["resolved"]
    return solve(0.0) + ["painleve"]


class Motor:
    """The armature voltage: a first-order lag towards the commanded voltage."""

    def __init__(self, p):
        self.lag, self.volts, self.voltage = p["actuator_lag"], p["voltage"], 0.0
        self.start, self.target = 0.0, 0.0

    def command(self, applied):
        self.start = self.voltage
        self.target = 0.0 if applied < 0 else (2 * applied - 1) * self.volts

    def at(self, t):
        """The voltage `t` seconds after the last command."""
        if self.lag <= 0:
            self.voltage = self.target
        else:
            self.voltage = self.target + (self.start - self.target) * math.exp(-t / self.lag)
        return self.voltage


class Encoders:
    """Position and angle with noise and counts; velocities from differences over a step."""

    def __init__(self, p, rng):
        self.p, self.rng, self.last = p, rng, None

    def count(self, value, std, resolution):
        if std > 0:
            value = value + std * self.rng.standard_normal()
        return value if resolution <= 0 else math.floor(value / resolution + 0.5) * resolution

    def read(self, state):
        p = self.p
        x = self.count(state[0], p["x_noise"], p["x_resolution"])
        th = self.count(state[2], p["theta_noise"], p["theta_resolution"])
        if not p["velocity_from_encoders"]:
            v = (state[1], state[3])
        elif self.last is None:
            v = (0.0, 0.0)
        else:
            v = ((x - self.last[0]) / p["tau"], (th - self.last[1]) / p["tau"])
        self.last = (x, th)
        return [x, v[0], th, v[1]]


def semi_implicit_euler(derivative, state, h):
    """One step: velocities from the accelerations at the start, positions from the new ones."""
    state = np.array(state, dtype=float)
    acc = derivative(state)[[1, 3]]
    state[[1, 3]] += h * acc
    state[[0, 2]] += h * state[[1, 3]]
    return state


def episode(p, seed, actions):
    """Observations and true states of an episode of `actions` from reset(seed)."""
    assert p["integrator"] == "semi-implicit-euler"
    rng = np.random.default_rng(seed)
    state = rng.uniform(-0.05, 0.05, size=4)
    encoders, motor = Encoders(p, rng), Motor(p)
    queue = [-1.0] * p["delay_steps"]
    gain = p["gear_ratio"] * p["torque_constant"] / (p["armature_resistance"] * p["pinion_radius"])
    brake = p["gear_ratio"] ** 2 * p["torque_constant"] * p["back_emf_constant"] / (
        p["armature_resistance"] * p["pinion_radius"] ** 2) + p["cart_damping"]
    h = p["tau"] / p["substeps"]
    out = [{"obs": encoders.read(state), "state": state.tolist()}]
    for a in actions:
        queue.append(float(a))
        motor.command(queue.pop(0))
        for j in range(p["substeps"]):
            force = gain * motor.at((j + 1) * h) - brake * state[1]

            def derivative(s):
                x_acc, th_acc, _, _ = accelerations(p, s, force)
                return np.array([s[1], x_acc, s[3], th_acc])

            state = semi_implicit_euler(derivative, state, h)
        out.append({"obs": encoders.read(state), "state": state.tolist()})
        if abs(state[0]) > 2.4 or abs(state[2]) > math.radians(12):
            break
    return out


def main():
    rng = np.random.default_rng(20261218)
    cases = []
    for i in range(300):
        p = dict(IP02)
        if i % 3 == 1:
            p["cart_friction"] = float(rng.uniform(0.0, 0.5))
        if i % 3 == 2:
            p["cart_friction"] = float(rng.uniform(0.5, 3.0))  # big enough that N_c can turn negative
            p["masspole"] = float(rng.uniform(0.1, 2.0))
        s = [float(rng.uniform(-2, 2)), float(rng.uniform(-3, 3)), float(rng.uniform(-math.pi, math.pi)),
             float(rng.uniform(-20, 20))]
        cases.append((p, s, float(rng.uniform(-30, 30)), "any"))
    # The rig's range: Coulomb friction up to 1, the pole within 12 degrees of upright.
    for i in range(300):
        p = dict(IP02)
        p["cart_friction"] = float(rng.uniform(0.0, 1.0))
        p["masspole"] = float(rng.uniform(0.1, 2.0))
        s = [float(rng.uniform(-2.4, 2.4)), float(rng.uniform(-3, 3)),
             float(rng.uniform(-math.radians(12), math.radians(12))), float(rng.uniform(-20, 20))]
        cases.append((p, s, float(rng.uniform(-30, 30)), "rig"))
    out_cases = []
    for p, s, force, kind in cases:
        x_acc, th_acc, normal, rule = accelerations(p, s, force)
        out_cases.append({"params": {k: p[k] for k in ["cart_friction", "masspole"]}, "state": s, "force": force,
                          "range": kind, "x_acc": x_acc, "theta_acc": th_acc, "normal": normal, "rule": rule})
    cases = out_cases
    rules = {}
    for c in cases:
        rules[(c["range"], c["rule"])] = rules.get((c["range"], c["rule"]), 0) + 1
    print(rules)
    episodes = []
    for seed, noisy in [(0, False), (1, False), (7, True), (42, True)]:
        p = dict(IP02)
        if noisy:
            p.update(x_noise=1e-4, theta_noise=2e-3, cart_friction=0.05)
        actions = [int(a) for a in np.random.default_rng(1000 + seed).integers(0, 2, size=200)]
        episodes.append({"seed": seed, "params": {k: p[k] for k in ["x_noise", "theta_noise", "cart_friction"]},
                         "actions": actions, "steps": episode(p, seed, actions)})
    out = Path(__file__).with_name("physical_fixtures.json")
    out.write_text(json.dumps({"numpy": np.__version__, "accelerations": cases, "episodes": episodes}) + "\n")
    print(f"wrote {out}: {len(cases)} accelerations, {len(episodes)} episodes")


if __name__ == "__main__":
    main()
