"""The cold start of a lap solve: the quasi-steady state of the car along the centre line."""
from __future__ import annotations

import numpy as np

from winglap.ocp.car import vehicle
from winglap.ocp.car.params import CarParams
from winglap.ocp.car.qss import qss_lap


def quasi_steady_guess(tr, car: CarParams, length: float, aero, friction_margin: float = 0.9):
    """Physical states (5, N) and controls (2, N) of the quasi-steady lap on the centre line of
    transcription ``tr`` (lap ``length`` [m]) with car aero ``aero`` (CLA, CDA, beta_f).

    The speed profile is the forward-backward point-mass lap (with downforce, drag, power and
    the friction margin ``friction_margin``); at every node the side slip, steer and
    longitudinal command are then solved (Newton, on the same vehicle model) so that the car
    is in quasi-steady equilibrium: yaw rate v*kappa, no side-slip or yaw acceleration, and the
    longitudinal acceleration of the speed profile.
    """
    CLA, CDA, beta = float(aero.CLA), float(aero.CDA), float(aero.beta_f)
    q = qss_lap(car, tr.s, tr.kappa, length, CLA, CDA, beta, friction_margin)
    v, r = q.v, q.v * tr.kappa
    y = np.vstack([np.zeros(tr.N), np.clip(car.wheelbase * tr.kappa, -car.delta_max, car.delta_max),
                   car.mass * q.ax])  # vy, delta, Fx

    def residual(y):
        b = vehicle.body_dynamics(car, v, y[0], r, y[1], y[2], CLA, CDA, beta)
        # body-frame balance: vx_dot - vy r = ax_target, vy_dot + vx r = v^2 kappa
        return np.vstack([b["vx_dot"] - y[0] * r - q.ax, b["vy_dot"] + v * r - v * r, b["r_dot"]])

    steps = np.array([1e-4, 1e-6, 1.0])[:, None]
    for _ in range(12):
        res = residual(y)
        J = np.empty((tr.N, 3, 3))
        for j in range(3):
            dy = np.zeros_like(y)
            dy[j] = steps[j]
            J[:, :, j] = ((residual(y + dy) - res) / steps[j]).T
        try:
            step = np.linalg.solve(J, res.T[:, :, None])[:, :, 0].T
        except np.linalg.LinAlgError:
            break
        y = y - np.clip(step, -np.array([[1.0], [0.05], [5e3]]), np.array([[1.0], [0.05], [5e3]]))
        y[1] = np.clip(y[1], -car.delta_max, car.delta_max)
        y[2] = np.clip(y[2], -car.brake_force_max, car.drive_force_max)
    X = np.vstack([np.zeros(tr.N), np.zeros(tr.N), v, y[0], r])
    U = np.vstack([y[1], y[2]])
    return X, U
