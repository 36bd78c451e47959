"""What ``winglap shoot`` prints: one shooting lap time and its design gradient, with timings."""
from __future__ import annotations

import math
import time

import jax.numpy as jnp

from winglap.aero import DEFAULT_LAP_MODEL, AeroModel, get_model
from winglap.ocp.car.params import CarParams
from winglap.ocp.shooting.settings import Driver, Integrator
from winglap.ocp.shooting.simulator import ShootingLap


def shoot_summary(track_spec, design=None, *, reference="centre", model: str | AeroModel = DEFAULT_LAP_MODEL,
                  car: CarParams | None = None, driver: Driver | None = None,
                  integrator: Integrator | None = None, **kw) -> dict:
    """What ``winglap shoot --track T [--design D] [--json]`` prints.

    ``track_spec``: a bundled name, a CSV path or a :class:`winglap.tracks.Track`;
    ``design``: ``None``/``"baseline"``, ``name=value`` overrides (str or list)
    or a JSON file (:meth:`winglap.aero.design.DesignSpace.parse`), or a design vector;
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
