"""The shooting simulator's settings: the driver model's gains and margins, the integrator."""
from __future__ import annotations

from dataclasses import dataclass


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
