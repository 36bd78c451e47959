"""Forward-shooting lap simulator in JAX: the OCP's car, a 7-speed gearbox and a driver.

The car is the OCP's vehicle model itself (:func:`ocp.vehicle.body_dynamics`
and :func:`ocp.vehicle.curvilinear_rates`, called on JAX arrays through
:mod:`aero.xp`, never copied).  Around it:

* **States** in the curvilinear frame of the track's centre line,
  ``(s, n, xi, vx, vy, r)``, integrated *in time* at a fixed step ``dt``
  (default 0.02 s, Heun's explicit trapezoidal rule; RK4 selectable) inside one
  ``jax.lax.scan`` over a fixed number of steps (the lap plus a margin).  ``s``
  is not wrapped: the lap starts at arc length ``s0`` and ends where ``s``
  crosses ``s0 + L``; the lap time is read there by linear interpolation
  between the two steps that straddle the crossing (a continuous function of
  the design).  ``s0`` is the apex of the slowest corner of the reference
  line, where the car's speed is pinned by the cornering limit, and the car
  starts there in steady cornering (side slip and steer solved by Newton): a
  flying lap (the position of the timing line does not change the time of a
  periodic lap).
* **Driver**, a digital one: its commands are computed once per step and held
  over the step.  Steering: linearised pure pursuit of the reference line
  (the centre line, or a racing line such as the OCP's) with a look-ahead
  distance growing with speed, path-curvature feed-forward, yaw-rate feedback
  and slide control (counter-steer when the rear slip angle passes
  ``slip_limit_rear``, less steer when the front passes ``slip_limit_front``).
  Throttle/brake: feed-forward of the target's deceleration + a proportional
  law on the target speed (:mod:`ocp.shooting_target`: the quasi-steady limit
  speed on the line computed in JAX from the *design's* aero with a friction
  margin), minus a little speed when the car is about to run wide.
* **Limits**: the longitudinal command is saturated (smoothly) by the engine
  in the current gear, the traction cap, the brake force limit and by what
  each axle's friction ellipse leaves after its lateral force (traction
  control / ABS at ``ellipse_max``); the steering by the lock.  The OCP
  imposes the same ellipse as a constraint, so the car is the same.
* **Gearbox**: 7 ratios from the car parameters; upshift when the engine
  speed exceeds ``rpm_max``, downshift below ``rpm_shift_down`` (one gear per
  step).  Engine: constant torque below ``rpm_shift_down``, constant power
  ``power_max`` from there to the rev limit (a smooth cut above
  :data:`RPM_LIMIT`).  With this curve the envelope of the gear curves is the
  OCP's power model ``min(drive_force_max, eta P / v)``; see
  ``power_band_droop`` to give the engine a power peak instead.

Everything is smooth (``smooth_max0``-based clips and minima) except the gear
index, which is a discrete state; with a flat power band the drive force is
continuous across a shift, so ``jax.grad`` of the lap time is meaningful (it
agrees with central differences of the simulator, see the tests).

The design ``theta`` is always a traced array; car parameters are Python
constants; track arrays are traced arguments, so tracks that share the grid
size and the number of steps (both bucketed) share one compiled function.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from winglap.aero import DEFAULT_LAP_MODEL, AeroModel, compose, get_model
from winglap.aero import xp
from winglap.aero.surrogate import WingAero

from winglap.ocp.car import vehicle
from winglap.ocp.car.params import CarParams, default_car
from winglap.ocp.car.qss import qss_lap
from winglap.ocp.shooting.driver import target_speed

jax.config.update("jax_enable_x64", True)

RPM_LIMIT = 15000.0  # [1/min] rev limiter (FIA 2022); the driver upshifts at car.rpm_max
RPM_TO_RAD = 2.0 * math.pi / 60.0


# --------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class Driver:
    """Driver model gains and margins (all plain floats: part of the compiled function)."""

    friction_margin: float = 0.95  # target speed uses this share of the tyres' peak grip
    ellipse_max: float = 0.98  # traction control / ABS: friction-ellipse use the driver allows
    lookahead_min: float = 8.0  # [m] pure-pursuit look-ahead at standstill
    lookahead_time: float = 0.45  # [s] look-ahead growth with speed
    curvature_preview: float = 0.10  # [s] path-curvature feed-forward taken this far ahead
    yaw_gain: float = 0.15  # [rad per rad/s] steering per yaw-rate error
    speed_gain: float = 20.0  # [1/s] proportional gain on the speed error
    speed_preview: float = 0.0  # [s] target speed taken this far ahead
    wide_deadband: float = 1.0  # [m] predicted offset to the outside of a corner tolerated ...
    wide_gain: float = 2.0  # [m/s per m] ... beyond which the driver takes speed off the target
    power_band_droop: float = 0.0  # 0: flat power from rpm_shift_down to the limit
    # slide control (the Pacejka peak is near 0.14 rad; 0.085 rad gives ~93 %, 0.12 rad ~99 %)
    slip_limit_rear: float = 0.085  # [rad] rear slip angle beyond which the driver counter-steers
    slip_gain_rear: float = 6.0  # [rad/rad] counter-steer per rad of rear slip beyond the limit
    slip_limit_front: float = 0.12  # [rad] front slip angle beyond which more steer is taken off
    slip_gain_front: float = 1.0  # [rad/rad] steer reduction per rad of front slip beyond the limit
    continuous_steering: bool = False  # steering law re-evaluated at every stage (default: held over the step)


@dataclass(frozen=True)
class Integrator:
    dt: float = 0.02  # [s] fixed step
    method: str = "heun"  # "heun" (explicit trapezoidal, 2 stages) or "rk4"
    grid_ds: float = 2.0  # [m] target spacing of the line tables (bucketed to multiples of 512 nodes)
    steps_margin: float = 1.12  # steps cover margin x the quasi-steady lap time (more if the lap is not done)
    steps_bucket: int = 500
    checkpoint: bool = True  # rematerialise each step in the backward pass (memory for vmap)
    unroll: int = 1


# --------------------------------------------------------------------------- the line
@dataclass
class ReferenceLine:
    """The line the driver follows, tabulated on a uniform periodic grid of the track's s.

    Columns of :attr:`table` (M, 7): n_ref, chi_ref (line heading relative to
    the track tangent), kappa_line (the line's own curvature), kappa_c (the
    centre line's curvature, for the curvilinear equations), w_left, w_right,
    dsig (the line's arc length from node i to i+1).
    """

    name: str
    length: float
    s: np.ndarray
    table: np.ndarray
    s_start: float
    track: object = field(repr=False, default=None)

    COLS = ("n_ref", "chi_ref", "kappa_line", "kappa_c", "w_left", "w_right", "dsig")

    @property
    def M(self) -> int:
        return self.table.shape[0]

    def col(self, name: str) -> np.ndarray:
        return self.table[:, self.COLS.index(name)]


def _grid_size(length: float, ds: float, bucket: int = 512) -> int:
    return int(bucket * max(1, math.ceil(length / ds / bucket)))


def _periodic_smooth(x: np.ndarray, h: float, sigma_m: float) -> np.ndarray:
    if sigma_m <= 0:
        return x
    M = x.size
    k = np.fft.rfftfreq(M, d=h)
    return np.fft.irfft(np.fft.rfft(x) * np.exp(-0.5 * (2 * np.pi * k * sigma_m) ** 2), n=M)


def reference_line(track, reference="centre", *, grid_ds: float = 2.0, smooth_m: float = 4.0,
                   edge_margin: float = 1.0, car: CarParams | None = None,
                   grid_size: int | None = None) -> ReferenceLine:
    """Tabulate the driver's reference line.

    ``reference``: ``"centre"``; a :class:`~ocp.results.LapResult` (its racing
    line ``traces['n']``); or a pair ``(s, n)`` of arrays (lateral offset of the
    line along the track's s, periodic).  The racing line is smoothed with a
    Gaussian of ``smooth_m`` metres before its curvature is taken, after being
    pulled ``edge_margin`` metres inside the car's usable width.  The grid has
    ``grid_size`` nodes (default: spacing about ``grid_ds``, rounded up to a
    multiple of 512 nodes so that tracks of similar length share compiled code).
    """
    L = float(track.length)
    M = _grid_size(L, grid_ds) if grid_size is None else int(grid_size)
    h = L / M
    s = np.arange(M) * h
    kc = np.asarray(track.kappa_at(s), float)
    wl, wr = (np.asarray(w, float) for w in track.widths_at(s))
    if isinstance(reference, str):
        if reference not in ("centre", "center"):
            raise ValueError(f"unknown reference line {reference!r}: use 'centre', a LapResult or (s, n)")
        n_ref = np.zeros(M)
        name = "centre"
    else:
        if hasattr(reference, "traces"):
            s_r, n_r = reference.traces["s"], reference.traces["n"]
            name = f"ocp racing line ({reference.track}, ds={reference.ds:g})"
        else:
            s_r, n_r = reference
            name = "given line"
        n_ref = np.interp(s, np.asarray(s_r, float), np.asarray(n_r, float), period=L)
        # keep the line edge_margin inside the car's usable width (scaled towards the centre,
        # so it stays smooth): a line that touches the edges, as the OCP's does, leaves a
        # tracking driver no room for error
        half = default_car().half_width if car is None else car.half_width
        hi = np.maximum(wl - half, 1e-3)
        lo = np.maximum(wr - half, 1e-3)
        scale = np.where(n_ref >= 0, np.maximum(hi - edge_margin, 0.0) / hi,
                         np.maximum(lo - edge_margin, 0.0) / lo)
        n_ref = np.clip(n_ref * scale, -(lo - edge_margin), hi - edge_margin)
        n_ref = _periodic_smooth(n_ref, h, smooth_m)
    dn = (np.roll(n_ref, -1) - np.roll(n_ref, 1)) / (2 * h)
    g = 1.0 - n_ref * kc
    chi = np.arctan2(dn, g)
    dchi = (np.roll(chi, -1) - np.roll(chi, 1)) / (2 * h)
    stretch = np.hypot(dn, g)  # d sigma / ds
    k_line = (kc + dchi) / stretch
    dsig = 0.5 * h * (stretch + np.roll(stretch, -1))
    table = np.column_stack([n_ref, chi, k_line, kc, wl, wr, dsig])
    line = ReferenceLine(name=name, length=L, s=s, table=table, s_start=0.0, track=track)
    return line


# --------------------------------------------------------------------------- helpers (JAX)
def _smin(a, b, eps):
    """Smooth min(a, b)."""
    return a - xp.smooth_max0(a - b, eps)


def _sclip(x, lo, hi, eps):
    """Smooth clip of x to [lo, hi] (lo < hi), C-infinity, exact far from the bounds."""
    return lo + xp.smooth_max0(x - lo, eps) - xp.smooth_max0(x - hi, eps)


def _lookup(table, s, h, M):
    """Periodic linear interpolation of the rows of ``table`` (M, K) at arc length ``s``."""
    x = s / h
    i0 = jnp.floor(x)
    w = x - i0
    i = jax.lax.rem(i0.astype(jnp.int32), jnp.int32(M))  # s >= 0 here: rem is the periodic wrap
    j = jax.lax.rem(i + 1, jnp.int32(M))
    take = jax.lax.dynamic_index_in_dim
    return take(table, i, keepdims=False) * (1.0 - w) + take(table, j, keepdims=False) * w


def engine_force(car: CarParams, vx, ratio, droop: float = 0.0):
    """Drive-force limit [N] at the wheels in the gear of overall ratio ``ratio`` (incl. final drive).

    Engine power: ``power_max`` x min(rpm/rpm_shift_down, 1) (constant torque below
    the downshift speed), optionally drooping quadratically away from the middle of the
    shift band, faded out above :data:`RPM_LIMIT`; then the traction cap.
    """
    rpm = vx * ratio / car.wheel_radius / RPM_TO_RAD
    frac = _smin(rpm / car.rpm_shift_down, 1.0, 0.02)
    if droop:
        mid = 0.5 * (car.rpm_max + car.rpm_shift_down)
        half = 0.5 * (car.rpm_max - car.rpm_shift_down)
        frac = frac * (1.0 - droop * ((rpm - mid) / half) ** 2)
    cut = 0.5 * (1.0 - jnp.tanh((rpm - RPM_LIMIT) / 100.0))
    f = car.wheel_power * frac * cut / jnp.maximum(vx, 1.0)
    return _smin(f, car.drive_force_max, 200.0), rpm


# --------------------------------------------------------------------------- the simulation
def _build(car: CarParams, wing_fn: Callable, drv: Driver, itg: Integrator, M: int, nsteps: int):
    """The pure JAX lap function ``run(theta, table, L, s0) -> dict`` for fixed sizes."""
    ratios = jnp.asarray([g * car.final_drive for g in car.gears])
    n_gears = len(car.gears)
    dt = itg.dt
    m = car.mass
    l = car.wheelbase
    C = {c: i for i, c in enumerate(ReferenceLine.COLS)}

    def aero3(theta):
        w = wing_fn(theta)
        ca_ = compose(WingAero(w[0], w[1], w[2]))
        return ca_.CLA, ca_.CDA, ca_.beta_f

    def run(theta, table, L, s0):
        CLA, CDA, beta = aero3(theta)
        h = L / M
        # columns used inside the loop, sliced once here (a slice inside the scan body is a copy per step)
        k_line_col = table[:, C["kappa_line"]]
        k_c_col = table[:, C["kappa_c"]]
        # The target speed table depends on the design only through a3 = (CLA, CDA, beta_f).
        # The loop reads it as v0(s) + J(s) . (a3 - a3_stopped), with v0 and J = dv/da3 (forward
        # mode, 3 tangents) held constant: the same values and the same first derivatives as
        # reading the table itself, but the reverse pass then accumulates a 3-vector per step
        # instead of a cotangent the size of the table.
        a3 = jnp.stack([CLA, CDA, beta])

        def target(a):
            v = target_speed(car, k_line_col, table[:, C["dsig"]], a[0], a[1], a[2], drv.friction_margin)
            return v, v

        J, v_t = jax.jacfwd(target, has_aux=True)(a3)  # (M, 3), (M,)
        tgt_tab = jnp.concatenate([v_t[:, None], J], axis=1)
        tgt_tab = jnp.concatenate([tgt_tab, (jnp.roll(tgt_tab, -1, 0) - jnp.roll(tgt_tab, 1, 0)) / (2.0 * h)], 1)
        spd = jax.lax.stop_gradient(tgt_tab)  # columns: v, dv/da3 (3), dv/ds, d2v/(ds da3) (3)
        da3 = a3 - jax.lax.stop_gradient(a3)  # zero, with the derivative of a3

        def target_at(s):
            row = _lookup(spd, s, h, M)
            return row[0] + row[1:4] @ da3, row[4] + row[5:8] @ da3

        def resist(vx):
            down, drag = vehicle.aero_forces(car, CLA, CDA, vx)
            return drag + car.rolling_resistance * (m * car.g + down)

        def steady_corner(vx, r, Fx):
            """Side-slip velocity and steer [m/s, rad] of steady cornering at (vx, r) (Newton)."""

            def res(z):
                b = vehicle.body_dynamics(car, vx, z[0], r, z[1], Fx, CLA, CDA, beta)
                return jnp.stack([b["vy_dot"] / 10.0, b["r_dot"]])

            # start from zero rear slip (vy = b r) and the kinematic steer; damped Newton steps
            # without derivatives, then one full Newton step from the (stopped) solution, which
            # carries the implicit-function derivative d(vy, delta)/d(design)
            cap = jnp.array([0.5, 0.02])

            def newton(_, z):
                dz = jnp.linalg.solve(jax.jacfwd(res)(z), res(z))
                return z - jnp.clip(dz, -cap, cap)

            z0 = jax.lax.stop_gradient(jnp.stack([car.b * r, l * r / vx]))
            z = jax.lax.stop_gradient(jax.lax.fori_loop(0, 16, newton, z0))
            z = z - jnp.linalg.solve(jax.lax.stop_gradient(jax.jacfwd(res)(z)), res(z))
            return z[0], z[1]

        def steer(y):
            """Linearised pure pursuit of the line + curvature feed-forward + yaw-rate feedback."""
            s, n, xi, vx, vy, r = y
            row = _lookup(table, s, h, M)
            v = jnp.sqrt(vx * vx + vy * vy)
            e = (n - row[C["n_ref"]]) * jnp.cos(row[C["chi_ref"]])
            course = xi + jnp.arctan(vy / vx) - row[C["chi_ref"]]
            Ld = drv.lookahead_min + drv.lookahead_time * vx
            k_ff = _lookup(k_line_col, s + drv.curvature_preview * vx, h, M)
            k_cmd = k_ff + 2.0 * (-e - Ld * jnp.sin(course)) / (Ld * Ld)
            delta_cmd = l * k_cmd + drv.yaw_gain * (v * k_cmd - r)
            if drv.slip_gain_rear or drv.slip_gain_front:
                # counter-steer when an axle's slip angle passes the limit (a driver catching a slide)
                a_f, a_r = vehicle.slip_angles(car, vx, vy, r, delta_cmd)
                eps, lr, lf = 0.005, drv.slip_limit_rear, drv.slip_limit_front
                over_r = xp.smooth_max0(a_r - lr, eps) - xp.smooth_max0(-a_r - lr, eps)
                over_f = xp.smooth_max0(a_f - lf, eps) - xp.smooth_max0(-a_f - lf, eps)
                delta_cmd = delta_cmd - drv.slip_gain_rear * over_r - drv.slip_gain_front * over_f
            return _sclip(delta_cmd, -car.delta_max, car.delta_max, 0.005)

        def rhs(y, delta, Fx):
            """Stage derivatives and the tyre state (for the next step's traction/ABS limits)."""
            s, n, xi, vx, vy, r = y
            kc = _lookup(k_c_col, s, h, M)
            b = vehicle.body_dynamics(car, vx, vy, r, delta, Fx, CLA, CDA, beta)
            dt_ds, dn_ds, dxi_ds = vehicle.curvilinear_rates(n, xi, vx, vy, r, kc)
            sdot = 1.0 / dt_ds
            dy = (sdot, dn_ds * sdot, dxi_ds * sdot, b["vx_dot"], b["vy_dot"], b["r_dot"])
            tyres = (b["Fy_front"], b["Fy_rear"], b["Fz_front"], b["Fz_rear"])
            return dy, tyres

        def axpy(y, a, k):
            return tuple(p + a * q for p, q in zip(y, k))

        def step(carry, _):
            y, tyres, gear = carry
            s, n, xi, vx, vy, r = y
            row = _lookup(table, s, h, M)
            delta = steer(y)
            # -- longitudinal: feed-forward + P on the target speed, previewed
            tgt = target_at(s + drv.speed_preview * vx)
            v_cmd = tgt[0]
            if drv.wide_gain:
                # running wide: the predicted offset from the line towards the outside of the
                # corner, beyond a dead band, takes speed off the target
                e = (n - row[C["n_ref"]]) * jnp.cos(row[C["chi_ref"]])
                course = xi + jnp.arctan(vy / vx) - row[C["chi_ref"]]
                Ld = drv.lookahead_min + drv.lookahead_time * vx
                e_pred = e + Ld * jnp.sin(course)
                wide = -e_pred * jnp.tanh(row[C["kappa_line"]] / 2e-3)
                v_cmd = v_cmd - drv.wide_gain * xp.smooth_max0(wide - drv.wide_deadband, 0.2)
            Fx_cmd = resist(vx) + m * (vx * tgt[1] + drv.speed_gain * (v_cmd - vx))
            # -- limits: engine in gear, traction cap, brakes, and what each axle's friction
            #    ellipse leaves after its lateral force (tyre state of the previous step's last stage)
            Fyf, Fyr, Fzf, Fzr = tyres
            grip_f = vehicle.peak_mu(car, Fzf) * Fzf
            grip_r = vehicle.peak_mu(car, Fzr) * Fzr
            rem_f = car.mu_x_over_mu_y * grip_f * jnp.sqrt(
                xp.smooth_max0(drv.ellipse_max - (Fyf / grip_f) ** 2, 1e-3))
            rem_r = car.mu_x_over_mu_y * grip_r * jnp.sqrt(
                xp.smooth_max0(drv.ellipse_max - (Fyr / grip_r) ** 2, 1e-3))
            ratio = ratios[gear]
            f_eng, rpm = engine_force(car, vx, ratio, drv.power_band_droop)
            drive_lim = _smin(f_eng, rem_r, 200.0)
            bb = car.brake_balance
            brake_lim = _smin(_smin(rem_f / bb, rem_r / (1.0 - bb), 200.0), car.brake_force_max, 200.0)
            Fx = _sclip(Fx_cmd, -brake_lim, drive_lim, 200.0)
            Fxf_c, Fxr_c, _ = vehicle.split_longitudinal(car, Fx)
            # -- one step with the longitudinal command held over it
            # (the steering is re-evaluated at every stage: a continuous-time driver; or held)
            st = steer if drv.continuous_steering else (lambda _y: delta)
            k1, _ = rhs(y, delta, Fx)
            if itg.method == "rk4":
                y2 = axpy(y, 0.5 * dt, k1)
                k2, _ = rhs(y2, st(y2), Fx)
                y3 = axpy(y, 0.5 * dt, k2)
                k3, _ = rhs(y3, st(y3), Fx)
                y4 = axpy(y, dt, k3)
                k4, tyres_new = rhs(y4, st(y4), Fx)
                y_new = tuple(a + dt / 6.0 * (p + 2.0 * q + 2.0 * u + w)
                              for a, p, q, u, w in zip(y, k1, k2, k3, k4))
            else:  # Heun (explicit trapezoidal rule)
                y2 = axpy(y, dt, k1)
                k2, tyres_new = rhs(y2, st(y2), Fx)
                y_new = tuple(a + 0.5 * dt * (p + q) for a, p, q in zip(y, k1, k2))
            # -- gearbox: shift rule on the engine speed at the end of the step
            rpm_new = y_new[3] * ratio / car.wheel_radius / RPM_TO_RAD
            up = (rpm_new > car.rpm_max) & (gear < n_gears - 1)
            down = (rpm_new < car.rpm_shift_down) & (gear > 0)
            gear_new = gear + up.astype(gear.dtype) - down.astype(gear.dtype)
            out = {
                "s": y_new[0], "n": y_new[1], "xi": y_new[2], "vx": y_new[3], "vy": y_new[4],
                "r": y_new[5], "delta": delta, "Fx": Fx, "gear": gear + 1, "rpm": rpm,
                "v_target": tgt[0],
                # friction-ellipse use as the OCP constrains it (tyre loads of the step start)
                "ellipse_front": (Fxf_c / (car.mu_x_over_mu_y * grip_f)) ** 2 + (Fyf / grip_f) ** 2,
                "ellipse_rear": (Fxr_c / (car.mu_x_over_mu_y * grip_r)) ** 2 + (Fyr / grip_r) ** 2,
                "margin_left": row[C["w_left"]] - car.half_width - n,
                "margin_right": row[C["w_right"]] - car.half_width + n,
            }
            return (y_new, tyres_new, gear_new), out

        # initial state: on the line at the start (slowest apex), at the target speed, steady yaw
        row0 = _lookup(table, s0, h, M)
        vx0 = target_at(s0)[0]
        r0 = vx0 * row0[C["kappa_line"]]
        vy0, d0 = steady_corner(vx0, r0, resist(vx0))
        zero = jnp.zeros_like(vx0)
        y0 = (s0 + zero, row0[C["n_ref"]] + zero, row0[C["chi_ref"]] - jnp.arctan(vy0 / vx0),
              vx0, vy0, r0)
        b_init = vehicle.body_dynamics(car, vx0, vy0, r0, d0, resist(vx0), CLA, CDA, beta)
        tyres0 = (b_init["Fy_front"], b_init["Fy_rear"], b_init["Fz_front"], b_init["Fz_rear"])
        rpm_all = vx0 * ratios / car.wheel_radius / RPM_TO_RAD
        gear0 = jnp.clip(jnp.sum(rpm_all > car.rpm_max), 0, n_gears - 1).astype(jnp.int32)
        body = jax.checkpoint(step, prevent_cse=False) if itg.checkpoint else step
        _, tr = jax.lax.scan(body, (y0, tyres0, gear0), None, length=nsteps, unroll=itg.unroll)

        # lap time: first crossing of s = s0 + L, linear between the straddling steps
        sig = jnp.concatenate([jnp.zeros(1), tr["s"] - s0])
        crossed = sig >= L
        k = jnp.argmax(crossed)
        ok = jnp.any(crossed)
        k = jnp.where(ok, k, nsteps)
        a, b = sig[k - 1], sig[k]
        lap = dt * (k - 1) + dt * (L - a) / (b - a)
        lap = jnp.where(ok, lap, jnp.nan)
        t = dt * jnp.arange(1, nsteps + 1)
        in_lap = t <= lap + dt
        big = 1e9
        margin = jnp.min(jnp.where(in_lap, jnp.minimum(tr["margin_left"], tr["margin_right"]), big))
        tr = dict(tr, t=t)
        return {"lap_time": lap, "traces": tr, "min_margin": margin, "v_target": v_t,
                "aero": jnp.stack([CLA, CDA, beta]), "n_steps_lap": k}

    return run


_CACHE: dict = {}


def _car_key(car: CarParams):
    return tuple(sorted(car.values.items()))


def _functions(car, wing_fn, wing_key, drv, itg, M, nsteps):
    key = (_car_key(car), wing_key, drv, itg, M, nsteps)
    f = _CACHE.get(key)
    if f is None:
        run = _build(car, wing_fn, drv, itg, M, nsteps)

        def lap(theta, table, L, s0):
            return run(theta, table, L, s0)["lap_time"]

        def lap_aux(theta, table, L, s0):
            out = run(theta, table, L, s0)
            v = jnp.sqrt(out["traces"]["vx"] ** 2 + out["traces"]["vy"] ** 2)
            in_lap = out["traces"]["t"] <= out["lap_time"] + itg.dt
            aux = {"min_margin": out["min_margin"], "v_max": jnp.max(jnp.where(in_lap, v, 0.0))}
            return out["lap_time"], aux

        vag = jax.value_and_grad(lap_aux, has_aux=True)
        f = {
            "run": jax.jit(run),
            "lap": jax.jit(lap),
            "vag": jax.jit(vag),
            "batch_lap": jax.jit(jax.vmap(lap, in_axes=(0, None, None, None))),
            "batch_vag": jax.jit(jax.vmap(vag, in_axes=(0, None, None, None))),
            "pure_run": run,
        }
        _CACHE[key] = f
    return f


# --------------------------------------------------------------------------- public API
@dataclass
class ShootResult:
    """One simulated lap (NumPy): lap time, whether the car stayed on the track, traces."""

    track: str
    reference: str
    model: str
    lap_time: float
    on_track: bool
    min_margin_m: float  # smallest distance of the car's side to a track edge [m] (negative: off)
    design: np.ndarray
    car_aero: dict
    traces: dict = field(repr=False)  # per step, up to the lap crossing
    v_target: np.ndarray = field(repr=False, default=None)  # (M,) on the line grid
    s_grid: np.ndarray = field(repr=False, default=None)
    s_start: float = 0.0


class ShootingLap:
    """The forward-shooting lap of one track for a given reference line, car and aero model.

    ``lap_time(theta)``, ``value_and_grad(theta)``, ``batch_value_and_grad(thetas)``
    and ``simulate(theta)`` (traces) run jitted functions; ``lap_time_fn`` is the
    pure JAX function ``theta -> T`` for use in user code (``jax.grad`` etc.).
    ``wing_fn`` replaces the aero model's wing by any JAX-callable
    ``theta -> [CLA, CDA, x_CoP]`` (e.g. :func:`ocp.shooting_bridge.external_wing`).
    ``grid_size`` (line table nodes) and ``n_steps`` (scan length) default to
    buckets derived from the track; give them to share one compiled function
    between tracks.
    """

    def __init__(self, track, reference="centre", *, model: str | AeroModel = DEFAULT_LAP_MODEL,
                 car: CarParams | None = None, driver: Driver | None = None,
                 integrator: Integrator | None = None, wing_fn: Callable | None = None,
                 edge_margin: float = 1.0, grid_size: int | None = None, n_steps: int | None = None):
        if isinstance(track, str):
            from winglap.tracks import load_track

            track = load_track(track)
        self.track = track
        self.model = get_model(model)
        self.space = self.model.space
        self.car = car or default_car()
        self.driver = driver or Driver()
        self.integrator = itg = integrator or Integrator()
        self.line = reference_line(track, reference, grid_ds=itg.grid_ds, edge_margin=edge_margin,
                                   car=self.car, grid_size=grid_size)
        if wing_fn is None:
            mdl = self.model

            def wing_fn(theta):
                w = mdl.wing(theta)
                return jnp.stack([w.CLA, w.CDA, jnp.asarray(w.x_CoP, dtype=jnp.float64)])

            wing_key = ("model", self.model.name)
        else:
            wing_key = ("fn", id(wing_fn))
        self.wing_fn = wing_fn
        # start at the slowest point of the line (baseline aero) and size the scan from the QSS lap
        aero = self.model.car(self.space.baseline)
        CLA, CDA, beta = float(aero.CLA), float(aero.CDA), float(aero.beta_f)
        k_line = self.line.col("kappa_line")
        q = qss_lap(self.car, self.line.s, k_line, self.line.length, CLA, CDA, beta,
                    self.driver.friction_margin)
        self.qss_lap_time = q.lap_time
        self.line.s_start = float(self.line.s[int(np.argmin(q.v_cap))])
        self._wing_key = wing_key
        self._set_steps(q.lap_time * itg.steps_margin if n_steps is None else n_steps * itg.dt)
        self._args = (jnp.asarray(self.line.table), jnp.float64(self.line.length),
                      jnp.float64(self.line.s_start))

    def _set_steps(self, horizon_s: float) -> None:
        itg = self.integrator
        self.n_steps = int(math.ceil(horizon_s / itg.dt / itg.steps_bucket)) * itg.steps_bucket
        self._f = _functions(self.car, self.wing_fn, self._wing_key, self.driver, itg, self.line.M,
                             self.n_steps)

    def _retry(self, value) -> bool:
        """After a lap that did not reach the line within the horizon: lengthen it (once per call)."""
        if np.all(np.isfinite(np.asarray(value))) or self.n_steps * self.integrator.dt > 3 * self.qss_lap_time:
            return False
        self._set_steps(self.n_steps * self.integrator.dt * 1.5)
        return True

    # -- pure functions ---------------------------------------------------------------
    def lap_time_fn(self, theta):
        """Pure JAX ``theta -> lap time`` (traceable, differentiable, vmappable)."""
        return self._f["pure_run"](theta, *self._args)["lap_time"]

    def _theta(self, theta):
        if theta is None:
            theta = self.space.baseline
        if not isinstance(theta, jax.Array):
            theta = jnp.asarray(self.space.validate(theta))
        return theta

    # -- jitted evaluations ------------------------------------------------------------
    def _call(self, name, theta):
        def lap_of(out):
            if isinstance(out, dict):
                return out["lap_time"]
            if name.endswith("vag"):
                return out[0][0]
            return out

        out = self._f[name](theta, *self._args)
        if self._retry(lap_of(out)):
            out = self._f[name](theta, *self._args)
        return out

    def lap_time(self, theta=None) -> float:
        """Lap time [s] (NaN if the car did not complete the lap)."""
        return float(self._call("lap", self._theta(theta)))

    def value_and_grad(self, theta=None) -> tuple[float, np.ndarray]:
        """Lap time [s] and ``jax.grad`` of it [s per design unit] (reverse mode)."""
        T, g, _ = self.value_grad_aux(theta)
        return T, g

    def value_grad_aux(self, theta=None) -> tuple[float, np.ndarray, dict]:
        """As :meth:`value_and_grad`, plus ``{"min_margin", "v_max"}`` of the same lap."""
        (T, aux), g = self._call("vag", self._theta(theta))
        return float(T), np.asarray(g), {k: float(v) for k, v in aux.items()}

    def batch_lap_time(self, thetas) -> np.ndarray:
        return np.asarray(self._call("batch_lap", jnp.asarray(thetas, dtype=jnp.float64)))

    def batch_value_and_grad(self, thetas) -> tuple[np.ndarray, np.ndarray]:
        """``jax.vmap`` of value_and_grad over a batch (B, n_design) of designs."""
        (T, _), g = self._call("batch_vag", jnp.asarray(thetas, dtype=jnp.float64))
        return np.asarray(T), np.asarray(g)

    def simulate(self, theta=None) -> ShootResult:
        """One lap with all traces (up to the crossing of the lap line)."""
        theta = self._theta(theta)
        out = self._call("run", theta)
        lap = float(out["lap_time"])
        k = int(out["n_steps_lap"])
        tr = {key: np.asarray(v)[: k + 1] for key, v in out["traces"].items()}
        tr["s_lap"] = tr["s"] - self.line.s_start
        tr["s_track"] = np.mod(tr["s"], self.line.length)
        tr["v"] = np.hypot(tr["vx"], tr["vy"])
        a = np.asarray(out["aero"])
        margin = float(out["min_margin"])
        return ShootResult(
            track=self.track.name, reference=self.line.name, model=self.model.name, lap_time=lap,
            on_track=bool(np.isfinite(lap) and margin >= 0.0), min_margin_m=margin,
            design=np.asarray(theta), car_aero={"CLA": a[0], "CDA": a[1], "beta_f": a[2]},
            traces=tr, v_target=np.asarray(out["v_target"]), s_grid=self.line.s,
            s_start=self.line.s_start)


# --------------------------------------------------------------------------- CLI entry point
def shoot_summary(track_spec, design=None, *, reference="centre", model: str | AeroModel = DEFAULT_LAP_MODEL,
                  car: CarParams | None = None, driver: Driver | None = None,
                  integrator: Integrator | None = None, **kw) -> dict:
    """What ``winglap shoot --track T [--design D] [--json]`` prints (SPEC section 10).

    ``track_spec``: a bundled name, a CSV path or a :class:`tracks.Track`;
    ``design``: ``None``/``"baseline"``, ``name=value`` overrides (str or list)
    or a JSON file (:meth:`aero.design.DesignSpace.parse`), or a design vector;
    ``reference``: ``"centre"``, ``"ocp"`` (solve the OCP at this design and follow
    its racing line), the path of a saved OCP result (``.npz``), a LapResult or ``(s, n)``.
    Returns ``{"lap_time_s", "dT_dtheta": {name: s per unit}, "compile_s", "run_s"}``
    and extras.  ``compile_s`` is the first call of lap time + gradient (trace,
    compile, one run) minus ``run_s``, the wall time of a second call.
    """
    if isinstance(track_spec, str):
        from winglap.tracks import load_track

        track = load_track(track_spec)
    else:
        track = track_spec
    mdl = get_model(model)
    if design is None or isinstance(design, (str, list, tuple)) and not (
            isinstance(design, (list, tuple)) and design and not isinstance(design[0], str)):
        theta = mdl.space.parse(design)
    else:
        theta = mdl.space.validate(design)
    if isinstance(reference, str) and reference.lower() == "ocp":
        from winglap.ocp.solver.lap import LapOCP  # the OCP's racing line at this design (one solve, ds = 2 m)

        reference = LapOCP(track, 2.0, mdl, car).solve(theta)
    elif isinstance(reference, str) and reference.lower().endswith(".npz"):
        from winglap.ocp.solver.results import LapResult  # a saved OCP result (winglap solve --out)

        reference = LapResult.load(reference)
    sim = ShootingLap(track, reference, model=mdl, car=car, driver=driver, integrator=integrator, **kw)
    th = jnp.asarray(theta)
    t0 = time.perf_counter()
    sim.value_grad_aux(th)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    T, g, aux = sim.value_grad_aux(th)
    run = time.perf_counter() - t0
    return {
        "lap_time_s": T,
        "dT_dtheta": {n: float(x) for n, x in zip(mdl.space.names, g)},
        "compile_s": max(first - run, 0.0),
        "run_s": run,
        "on_track": bool(math.isfinite(T) and aux["min_margin"] >= 0.0),
        "min_margin_m": aux["min_margin"],
        "v_max_kmh": aux["v_max"] * 3.6,
        "qss_lap_time_s": sim.qss_lap_time,
        "track": track.name,
        "reference": sim.line.name,
        "aero_model": mdl.name,
        "design": {n: float(x) for n, x in zip(mdl.space.names, theta)},
        "dt_s": sim.integrator.dt,
        "n_steps": sim.n_steps,
        "method": "forward shooting (JAX), Heun step, gradient by jax.grad (reverse mode)",
    }
