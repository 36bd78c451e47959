"""Quasi-steady-state (forward-backward) lap of a point-mass car on a fixed line.

Used as the OCP's initial guess and as an independent check of the point-mass
OCP variant.  The car is a point with whole-car aero; each axle has a friction
ellipse on its static + aero load (no load transfer), takes its yaw-balance
share of the lateral force ``m v^2 kappa``, the rear axle drives (capped by
wheel power and the traction cap) and braking follows the brake balance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from winglap.ocp.car.params import CarParams
from winglap.ocp.car.vehicle import aero_forces, axle_grip


@dataclass
class QSSResult:
    s: np.ndarray  # node positions [m]
    v: np.ndarray  # speed [m/s]
    v_cap: np.ndarray  # cornering speed limit [m/s]
    ax: np.ndarray  # longitudinal acceleration [m/s^2]
    lap_time: float  # [s]


def cornering_speed(car: CarParams, kappa, CLA, beta_f, friction_margin=1.0, v_top=150.0):
    """Largest v at which both axles hold their share of m v^2 |kappa| (vectorised bisection).

    In a steady corner the front axle carries b/l and the rear a/l of the
    lateral force (yaw balance).
    """
    k = np.abs(np.asarray(kappa, dtype=float))
    lo = np.zeros_like(k)
    hi = np.full_like(k, v_top)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        gf, gr = axle_grip(car, mid, CLA, beta_f)
        lat = car.mass * mid**2 * k
        ok = (lat * car.b / car.wheelbase <= friction_margin * gf) & (lat * car.a / car.wheelbase <= friction_margin * gr)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return lo


def long_force_limits(car: CarParams, v, kappa, CLA, CDA, beta_f, friction_margin=1.0):
    """(max drive force, max brake force) [N, both >= 0] at speed v on curvature kappa.

    Per-axle friction ellipses (static + aero loads): the drive force is what
    the rear axle has left after its lateral share (rear-wheel drive), capped
    by wheel power and the traction cap; the brake force is limited by
    whichever axle saturates first under the fixed brake balance.
    """
    gf, gr = (friction_margin * g for g in axle_grip(car, v, CLA, beta_f))
    lat = car.mass * v * v * np.abs(kappa)
    rem_f = np.sqrt(np.maximum(gf**2 - (lat * car.b / car.wheelbase) ** 2, 0.0)) * car.mu_x_over_mu_y
    rem_r = np.sqrt(np.maximum(gr**2 - (lat * car.a / car.wheelbase) ** 2, 0.0)) * car.mu_x_over_mu_y
    drive = np.minimum(np.minimum(rem_r, car.drive_force_max), car.wheel_power / np.maximum(v, 1.0))
    brake = np.minimum(np.minimum(rem_f / car.brake_balance, rem_r / (1.0 - car.brake_balance)),
                       car.brake_force_max)
    return drive, brake


def resistance(car: CarParams, v, CLA, CDA):
    down, drag = aero_forces(car, CLA, CDA, v)
    return drag + car.rolling_resistance * (car.mass * car.g + down)


def _scalar_accel(car: CarParams, CLA: float, CDA: float, beta_f: float, friction_margin: float):
    """``accel(v, kappa, forward)`` [m/s^2] on Python floats for the sequential sweeps: the
    drive (forward) or brake (backward) acceleration of :func:`long_force_limits` and
    :func:`resistance`, the same arithmetic in the same order (so the same bits), without
    numpy's per-call overhead on scalars."""
    rho_half, mass, g, l = 0.5 * car.rho, car.mass, car.g, car.wheelbase
    a, b, mu, ls, fzn = car.a, car.b, car.mu, car.load_sensitivity, car.fz_nominal
    mux, crr, bb = car.mu_x_over_mu_y, car.rolling_resistance, car.brake_balance
    drive_max, brake_max, power = car.drive_force_max, car.brake_force_max, car.wheel_power
    W = mass * g
    static_f, static_r = W * b / l, W * a / l
    sqrt = math.sqrt

    def accel(v, kappa, forward):
        q = rho_half * v * v
        down, drag = q * CLA, q * CDA
        Fzf = static_f + beta_f * down
        Fzr = static_r + (1.0 - beta_f) * down
        gf = friction_margin * (mu * (1.0 + ls * (Fzf - fzn) / fzn) * Fzf)
        gr = friction_margin * (mu * (1.0 + ls * (Fzr - fzn) / fzn) * Fzr)
        lat = mass * v * v * abs(kappa)
        res = drag + crr * (W + down)
        lr = lat * a / l
        rem_r = sqrt(max(gr**2 - lr**2, 0.0)) * mux
        if forward:
            drive = min(min(rem_r, drive_max), power / max(v, 1.0))
            return (drive - res) / mass
        lf = lat * b / l
        rem_f = sqrt(max(gf**2 - lf**2, 0.0)) * mux
        brake = min(min(rem_f / bb, rem_r / (1.0 - bb)), brake_max)
        return (brake + res) / mass

    return accel


def qss_lap(car: CarParams, s: np.ndarray, kappa: np.ndarray, length: float, CLA: float, CDA: float,
            beta_f: float, friction_margin: float = 1.0) -> QSSResult:
    """Forward-backward lap on nodes ``s`` (periodic, spacing ``ds``) with curvature ``kappa``.

    The speed update integrates v^2 with a midpoint (second-order) step, so
    the lap time converges as ds^2 like the OCP's trapezoidal rule.
    """
    N = len(s)
    ds = np.diff(np.r_[s, length])
    v_cap = cornering_speed(car, kappa, CLA, beta_f, friction_margin)
    start = int(np.argmin(v_cap))
    order = (start + np.arange(N)) % N

    accel = _scalar_accel(car, CLA, CDA, beta_f, friction_margin)

    def sweep(sign):
        vc = v_cap.tolist()
        v = list(vc)
        kap, hs = kappa.tolist(), ds.tolist()
        # both sweeps start at the slowest corner, where v = v_cap is binding
        idx = (order if sign > 0 else (start - np.arange(N)) % N).tolist()
        forward = sign > 0
        prev = idx[0]
        for i in idx[1:]:
            h = hs[prev] if forward else hs[i]
            k_mid = 0.5 * (kap[prev] + kap[i])
            v0 = v[prev]
            v_half = math.sqrt(max(v0**2 + h * accel(v0, k_mid, forward), 1.0))
            v_new = math.sqrt(max(v0**2 + 2 * h * accel(v_half, k_mid, forward), 1.0))
            v[i] = min(vc[i], v_new)
            prev = i
        return np.array(v)

    v = np.minimum(sweep(+1), sweep(-1))
    v_next = np.roll(v, -1)
    ax = (v_next**2 - v**2) / (2 * ds)
    lap = float(np.sum(2 * ds / (v + v_next)))
    return QSSResult(s=s, v=v, v_cap=v_cap, ax=ax, lap_time=lap)
