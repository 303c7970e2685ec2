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

(M_i: the cart's inertia with the motor rotor's; M_w: the cart's mass). The step around them
(motor force with back EMF, first-order voltage lag, one step of delay, substeps of
semi-implicit Euler, encoder noise and counts, velocities from differences) is written again
here from the docs of src/tasks/physical.rs. Random draws use NumPy's default_rng, which the
project reproduces bit for bit.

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
        return x_acc, theta_acc, Mw * g + V

    r = solve(1.0)
    if mu != 0.0 and r[2] != 0.0 and sgn(r[2]) != 1:
        r = solve(float(sgn(r[2])))
    return [float(v) for v in r]


def measure(value, std, resolution, rng):
    if std > 0:
        value = value + std * rng.standard_normal()
    if resolution > 0:
        value = round(value / resolution) * resolution
    return value


def read(p, s, previous, rng):
    x = measure(s[0], p["x_noise"], p["x_resolution"], rng)
    th = measure(s[2], p["theta_noise"], p["theta_resolution"], rng)
    if p["velocity_from_encoders"]:
        v = (0.0, 0.0) if previous is None else ((x - previous[0]) / p["tau"], (th - previous[1]) / p["tau"])
    else:
        v = (s[1], s[3])
    return [x, v[0], th, v[1]]


def episode(p, seed, actions):
    """Observations and true states of an episode of `actions` from reset(seed)."""
    rng = np.random.default_rng(seed)
    s = [float(v) for v in rng.uniform(-0.05, 0.05, size=4)]
    voltage, pending = 0.0, -1.0
    obs = read(p, s, None, rng)
    gain = p["gear_ratio"] * p["torque_constant"] / (p["armature_resistance"] * p["pinion_radius"])
    emf = p["gear_ratio"] ** 2 * p["torque_constant"] * p["back_emf_constant"] / (
        p["armature_resistance"] * p["pinion_radius"] ** 2)
    h = p["tau"] / p["substeps"]
    decay = math.exp(-h / p["actuator_lag"]) if p["actuator_lag"] > 0 else 0.0
    out = [{"obs": obs, "state": s}]
    for a in actions:
        applied, pending = (a, -1.0) if p["delay_steps"] == 0 else (pending, float(a))
        command = 0.0 if applied < 0 else (2 * applied - 1) * p["voltage"]
        for _ in range(p["substeps"]):
            voltage = command + (voltage - command) * decay
            force = gain * voltage - (emf + p["cart_damping"]) * s[1]
            x_acc, th_acc, _ = accelerations(p, s, force)
            x, x_dot, th, th_dot = s
            if p["integrator"] == "euler":
                s = [x + h * x_dot, x_dot + h * x_acc, th + h * th_dot, th_dot + h * th_acc]
            else:
                x_dot, th_dot = x_dot + h * x_acc, th_dot + h * th_acc
                s = [x + h * x_dot, x_dot, th + h * th_dot, th_dot]
        obs = read(p, s, (obs[0], obs[2]), rng)
        out.append({"obs": obs, "state": s})
        if abs(s[0]) > 2.4 or abs(s[2]) > 12 * 2 * math.pi / 360:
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
        force = float(rng.uniform(-30, 30))
        x_acc, th_acc, normal = accelerations(p, s, force)
        cases.append({"params": {k: p[k] for k in ["cart_friction", "masspole"]}, "state": s, "force": force,
                      "x_acc": x_acc, "theta_acc": th_acc, "normal": normal})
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
