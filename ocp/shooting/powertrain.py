"""The powertrain of the shooting car: the 7-speed gearbox and its shift rule, the engine's
drive-force curve in a gear.

Gearbox: the ratios of the car parameters times the final drive; upshift when the engine
speed exceeds ``rpm_max``, downshift below ``rpm_shift_down`` (one gear per step).  Engine:
constant torque below ``rpm_shift_down``, constant power ``power_max`` from there to the rev
limit (a smooth cut above :data:`RPM_LIMIT`): the envelope of the gear curves is then the
OCP's power model ``min(drive_force_max, eta P / v)``.
"""
from __future__ import annotations

import math

import jax.numpy as jnp

from winglap.aero import xp
from winglap.ocp.car.params import CarParams

RPM_LIMIT = 15000.0  # [1/min] rev limiter (FIA 2022); the driver upshifts at car.rpm_max
RPM_TO_RAD = 2.0 * math.pi / 60.0


def gear_ratios(car: CarParams):
    """Overall ratio (gearbox x final drive) of every gear, lowest first (JAX array)."""
    return jnp.asarray([g * car.final_drive for g in car.gears])


def engine_rpm(car: CarParams, vx, ratio):
    """Engine speed [1/min] at forward speed ``vx`` [m/s] in the gear of overall ratio ``ratio``."""
    return vx * ratio / car.wheel_radius / RPM_TO_RAD


def initial_gear(car: CarParams, vx, ratios):
    """Lowest gear index (from 0) whose engine speed at ``vx`` [m/s] does not exceed ``rpm_max``."""
    rpm_all = engine_rpm(car, vx, ratios)
    return jnp.clip(jnp.sum(rpm_all > car.rpm_max), 0, len(car.gears) - 1).astype(jnp.int32)


def shift(car: CarParams, gear, vx, ratio):
    """The gear index after a step ending at ``vx`` [m/s] in ``gear`` (overall ratio ``ratio``):
    one up above ``rpm_max``, one down below ``rpm_shift_down``."""
    rpm_new = engine_rpm(car, vx, ratio)
    up = (rpm_new > car.rpm_max) & (gear < len(car.gears) - 1)
    down = (rpm_new < car.rpm_shift_down) & (gear > 0)
    return gear + up.astype(gear.dtype) - down.astype(gear.dtype)


def engine_force(car: CarParams, vx, ratio, droop: float = 0.0):
    """Drive-force limit [N] at the wheels in the gear of overall ratio ``ratio`` (incl. final drive).

    Engine power: ``power_max`` x min(rpm/rpm_shift_down, 1) (constant torque below
    the downshift speed), optionally drooping quadratically away from the middle of the
    shift band, faded out above :data:`RPM_LIMIT`; then the traction cap.
    """
    rpm = engine_rpm(car, vx, ratio)
    frac = xp.smooth_min(rpm / car.rpm_shift_down, 1.0, 0.02)
    if droop:
        mid = 0.5 * (car.rpm_max + car.rpm_shift_down)
        half = 0.5 * (car.rpm_max - car.rpm_shift_down)
        frac = frac * (1.0 - droop * ((rpm - mid) / half) ** 2)
    cut = 0.5 * (1.0 - jnp.tanh((rpm - RPM_LIMIT) / 100.0))
    f = car.wheel_power * frac * cut / jnp.maximum(vx, 1.0)
    return xp.smooth_min(f, car.drive_force_max, 200.0), rpm
