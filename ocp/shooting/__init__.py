"""The JAX forward-shooting lap simulator (the OCP's car with a 7-speed gearbox and a driver),
the replay of OCP controls, and bridges from JAX to external code.
"""
from winglap._lazy import exports

_EXPORTS = {
    "ShootingLap": ".simulator",
    "ShootResult": ".simulator",
    "shoot_summary": ".summary",
    "reference_line": ".line",
    "ReferenceLine": ".line",
    "Driver": ".settings",
    "Integrator": ".settings",
    "engine_force": ".powertrain",
    "replay_ocp": ".replay",
    "ReplayResult": ".replay",
    "lap_time_ocp": ".bridge",
    "external_wing": ".bridge",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
