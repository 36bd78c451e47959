"""The vehicle model, written once for CasADi (the OCP) and JAX (the shooting simulator).

Single-track (bicycle) chassis with longitudinal, lateral and yaw freedom;
Pacejka magic-formula lateral tyre forces with load sensitivity on each axle;
longitudinal forces as commands limited by a friction ellipse per axle
(combined-slip closure); longitudinal load transfer; aero downforce split by
the balance ``beta_f`` and drag from the composed CLA/CDA; rear-wheel drive
with a power limit (the envelope of the gear curves: constant wheel power
above the traction cap); brakes with a fixed balance; a steering lock.

Sign conventions (ISO 8855): x forward, y left, yaw rate positive to the
left, steering positive to the left, longitudinal force positive driving.

Approximation stated once: the load transfer uses the longitudinal force sum
``Fx_f + Fx_r - drag - rolling`` (it leaves out the small ``-Fy_f sin(delta)``
term), which keeps normal loads explicit in the states and controls.
"""
from __future__ import annotations

from dataclasses import dataclass

from winglap.aero import xp

from winglap.ocp.car.params import CarParams

# smoothing width of the drive/brake split of the single longitudinal command [N]
FX_SPLIT_EPS = 200.0


@dataclass(frozen=True)
class AxleLoads:
    front: object
    rear: object


def aero_forces(car: CarParams, CLA, CDA, v):
    """Downforce [N] and drag [N] at speed ``v`` [m/s]."""
    q = 0.5 * car.rho * v * v
    return q * CLA, q * CDA


def split_longitudinal(car: CarParams, Fx):
    """Split the longitudinal command ``Fx`` [N] into axle forces.

    Positive ``Fx`` drives the rear axle; negative ``Fx`` brakes, shared by the
    brake balance.  The split is smoothed over :data:`FX_SPLIT_EPS` so the
    NLP stays twice differentiable.  Returns (Fx_front, Fx_rear, F_drive).
    """
    drive = xp.smooth_max0(Fx, FX_SPLIT_EPS)
    brake = Fx - drive  # = smooth_min0(Fx)
    return car.brake_balance * brake, drive + (1.0 - car.brake_balance) * brake, drive


def normal_loads(car: CarParams, downforce, beta_f, fx_sum):
    """Axle normal loads [N]: static + aero split by beta_f + longitudinal transfer."""
    W = car.mass * car.g
    l = car.wheelbase
    transfer = car.cog_height / l * fx_sum
    return AxleLoads(
        front=W * car.b / l + beta_f * downforce - transfer,
        rear=W * car.a / l + (1.0 - beta_f) * downforce + transfer,
    )


def peak_mu(car: CarParams, Fz):
    """Load-sensitive peak friction (Pacejka pDy2 form)."""
    return car.mu * (1.0 + car.load_sensitivity * (Fz - car.fz_nominal) / car.fz_nominal)


def axle_grip(car: CarParams, v, CLA, beta_f):
    """Peak friction force [N] of the (front, rear) axle at speed ``v`` [m/s] on its static
    + aero load (downforce split by ``beta_f``; no load transfer): mu(Fz) Fz per axle.

    The grip of the quasi-steady lap, the point-mass OCP and the shooting driver's target.
    """
    down, _ = aero_forces(car, CLA, 0.0, v)
    W = car.mass * car.g
    Fzf = W * car.b / car.wheelbase + beta_f * down
    Fzr = W * car.a / car.wheelbase + (1.0 - beta_f) * down
    return peak_mu(car, Fzf) * Fzf, peak_mu(car, Fzr) * Fzr


def magic_formula(car: CarParams, alpha, Fz):
    """Pure lateral force [N] of an axle at slip angle ``alpha`` [rad] and load ``Fz`` [N]."""
    D = peak_mu(car, Fz) * Fz
    Ba = car.B * alpha
    return D * xp.sin(car.C * xp.arctan(Ba - car.E * (Ba - xp.arctan(Ba))))


def slip_angles(car: CarParams, vx, vy, r, delta):
    af = delta - xp.arctan((vy + car.a * r) / vx)
    ar = -xp.arctan((vy - car.b * r) / vx)
    return af, ar


def body_dynamics(car: CarParams, vx, vy, r, delta, Fx, CLA, CDA, beta_f):
    """Time derivatives of the body states and the quantities constraints need.

    Inputs: body velocities vx, vy [m/s], yaw rate r [rad/s], road-wheel steer
    delta [rad], longitudinal command Fx [N], whole-car aero CLA, CDA [m^2] and
    front share beta_f.  Returns a dict with ``vx_dot, vy_dot, r_dot`` and the
    tyre forces, loads, friction-ellipse use and drive power.
    """
    down, drag = aero_forces(car, CLA, CDA, vx)
    Fxf, Fxr, drive = split_longitudinal(car, Fx)
    roll = car.rolling_resistance * (car.mass * car.g + down)
    fx_sum = Fxf + Fxr - drag - roll
    loads = normal_loads(car, down, beta_f, fx_sum)
    af, ar = slip_angles(car, vx, vy, r, delta)
    Fyf = magic_formula(car, af, loads.front)
    Fyr = magic_formula(car, ar, loads.rear)
    cd, sd = xp.cos(delta), xp.sin(delta)
    fx_body = Fxf * cd - Fyf * sd + Fxr - drag - roll
    fy_body = Fyf * cd + Fxf * sd + Fyr
    mz = car.a * (Fyf * cd + Fxf * sd) - car.b * Fyr
    mux = car.mu_x_over_mu_y
    ell_f = (Fxf / (mux * peak_mu(car, loads.front) * loads.front)) ** 2 + (
        Fyf / (peak_mu(car, loads.front) * loads.front)
    ) ** 2
    ell_r = (Fxr / (mux * peak_mu(car, loads.rear) * loads.rear)) ** 2 + (
        Fyr / (peak_mu(car, loads.rear) * loads.rear)
    ) ** 2
    return {
        "vx_dot": fx_body / car.mass + vy * r,
        "vy_dot": fy_body / car.mass - vx * r,
        "r_dot": mz / car.yaw_inertia,
        "ax": fx_body / car.mass,
        "ay": fy_body / car.mass,
        "Fx_front": Fxf, "Fx_rear": Fxr, "Fy_front": Fyf, "Fy_rear": Fyr,
        "Fz_front": loads.front, "Fz_rear": loads.rear,
        "ellipse_front": ell_f, "ellipse_rear": ell_r,
        "drive_force": drive, "power": drive * vx,
        "alpha_front": af, "alpha_rear": ar,
        "drag": drag, "downforce": down,
    }


def curvilinear_rates(n, xi, vx, vy, r, kappa):
    """Arc-length transformation: returns (dt/ds, dn/ds, dxi/ds)."""
    sdot = (vx * xp.cos(xi) - vy * xp.sin(xi)) / (1.0 - n * kappa)
    dt_ds = 1.0 / sdot
    return dt_ds, dt_ds * (vx * xp.sin(xi) + vy * xp.cos(xi)), dt_ds * r - kappa


def point_mass_limits(car: CarParams, v, kappa, CLA, CDA):
    """Point-mass ('g-g' with aero) car on a fixed line: returns ay_required, the
    total normal load and the drag at speed v.  Used by the quasi-steady solver
    and the point-mass OCP variant."""
    down, drag = aero_forces(car, CLA, CDA, v)
    Fz = car.mass * car.g + down
    return v * v * kappa, Fz, drag
