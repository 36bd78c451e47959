"""Car parameter set: load, save, validate."""
import pytest
from scipy.optimize import brentq

from winglap.ocp.car.params import ParameterError, default_car, load_car


def test_roundtrip(tmp_path):
    c = default_car()
    p = tmp_path / "car.toml"
    c.to_toml(p)
    assert load_car(p).values == c.values


def _write(tmp_path, text):
    p = tmp_path / "car.toml"
    p.write_text(text)
    return p


def _base_text(tmp_path):
    p = tmp_path / "base.toml"
    default_car().to_toml(p)
    return p.read_text()


def test_missing_key(tmp_path):
    t = "\n".join(l for l in _base_text(tmp_path).splitlines() if not l.startswith("yaw_inertia"))
    with pytest.raises(ParameterError, match=r"missing car parameter \[chassis\] yaw_inertia"):
        load_car(_write(tmp_path, t))


def test_negative_mass(tmp_path):
    t = _base_text(tmp_path).replace("mass = 830.0", "mass = -830.0")
    with pytest.raises(ParameterError, match="mass = -830.0 kg must be positive"):
        load_car(_write(tmp_path, t))


def test_wrong_unit_range(tmp_path):
    t = _base_text(tmp_path).replace("power_max = 750000.0", "power_max = 750.0")  # kW for W
    with pytest.raises(ParameterError, match=r"power_max = 750 W is outside the plausible range"):
        load_car(_write(tmp_path, t))


def test_not_a_number_and_bad_toml(tmp_path):
    t = _base_text(tmp_path).replace("mu = 1.7", 'mu = "high"')
    with pytest.raises(ParameterError, match="mu = 'high' is not a number"):
        load_car(_write(tmp_path, t))
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_car(_write(tmp_path, "[chassis\nmass = 3"))


def test_unknown_key(tmp_path):
    t = _base_text(tmp_path).replace("[tyre]", "[tyre]\ngrip_magic = 2.0")
    with pytest.raises(ParameterError, match="unknown car parameter"):
        load_car(_write(tmp_path, t))


def test_terminal_speed_of_baseline_car_is_about_350_kmh():
    """Power at the wheels balances drag + rolling resistance (baseline seed-incar car: CLA 3.5, CDA 1.1)."""
    c = default_car()

    def surplus(v):
        down = 0.5 * c.rho * 3.5 * v * v
        return c.wheel_power / v - 0.5 * c.rho * 1.1 * v * v - c.rolling_resistance * (c.mass * c.g + down)

    v = brentq(surplus, 10, 200)
    assert 340 < v * 3.6 < 370
