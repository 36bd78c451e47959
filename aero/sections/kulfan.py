"""Kulfan (CST) airfoil parameters: the shape, and a least-squares fit of NACA 4-digit sections.

The "CST with leading-edge modification" parameterisation NeuralFoil is trained
on (the AeroSandbox convention): with the class function C(x) = sqrt(x) (1 - x)
and the Bernstein polynomials B_i of degree 7,

    y_upper(x) = C(x) sum_i wu_i B_i(x) + x TE/2 + w_LE x (1 - x)^8.5
    y_lower(x) = C(x) sum_i wl_i B_i(x) - x TE/2 + w_LE x (1 - x)^8.5

x and y in chords, leading edge at (0, 0), trailing edge midpoint at (1, 0).
References: Kulfan, "Universal Parametric Geometry Representation Method",
J. Aircraft 45(1), 2008; Kulfan, "Modification of CST Airfoil Representation
Methodology", 2020 (the leading-edge term).

NACA 4-digit sections from their thickness and camber equations (Abbott & von
Doenhoff, Theory of Wing Sections, Dover 1959, section 6.4), with the original
trailing-edge coefficient -0.1015 (a finite trailing edge); the thickness is
laid off normal to the mean line.
"""
from __future__ import annotations

from math import comb

import numpy as np

from .neuralfoil import N_WEIGHTS

N_POINTS_PER_SIDE = 200  # cosine-spaced stations per surface used by the fit


def cosine_spacing(n: int) -> np.ndarray:
    """n stations on [0, 1] clustered at both ends: (1 - cos(theta)) / 2, theta in [0, pi]."""
    x = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, n))
    x[0], x[-1] = 0.0, 1.0
    return x


def parse_naca4(name: str) -> tuple[float, float, float]:
    """(max camber m, its position p, thickness t) [chords] of a name like 'naca4412' or '4412'."""
    digits = name.lower().strip().removeprefix("naca").strip()
    if len(digits) != 4 or not digits.isdigit():
        raise ValueError(f"{name!r} is not a NACA 4-digit section")
    return int(digits[0]) / 100, int(digits[1]) / 10, int(digits[2:]) / 100


def naca4_surfaces(m: float, p: float, t: float, n: int = N_POINTS_PER_SIDE) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower surface points of a NACA 4-digit section, each (n, 2) from leading to trailing edge."""
    xc = cosine_spacing(n)
    yt = 5 * t * (0.2969 * np.sqrt(xc) - 0.1260 * xc - 0.3516 * xc**2 + 0.2843 * xc**3 - 0.1015 * xc**4)
    p = p if p > 0 else 0.5  # symmetric sections: m = 0, any p
    fore = xc <= p
    yc = np.where(fore, m / p**2 * (2 * p * xc - xc**2), m / (1 - p) ** 2 * ((1 - 2 * p) + 2 * p * xc - xc**2))
    slope = np.where(fore, 2 * m / p**2 * (p - xc), 2 * m / (1 - p) ** 2 * (p - xc))
    theta = np.arctan(slope)
    upper = np.column_stack([xc - yt * np.sin(theta), yc + yt * np.cos(theta)])
    lower = np.column_stack([xc + yt * np.sin(theta), yc - yt * np.cos(theta)])
    return upper, lower


def selig_coordinates(upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """One (2n - 1, 2) contour from the upper trailing edge over the leading edge to the lower trailing edge."""
    return np.vstack([upper[::-1], lower[1:]])


def normalize(coordinates: np.ndarray) -> np.ndarray:
    """A contour (Selig order) moved, scaled and rotated: leading edge at (0, 0), trailing edge at (1, 0).

    The leading edge is the point farthest from the trailing-edge midpoint (as
    AeroSandbox's ``Airfoil.normalize``, which NeuralFoil's fits assume).
    """
    te = (coordinates[0] + coordinates[-1]) / 2
    distance = np.hypot(*(coordinates - te).T)
    le = coordinates[np.argmax(distance)]
    scale = 1 / distance.max()
    te_moved = (te - le) * scale
    angle = -np.arctan2(te_moved[1], te_moved[0])
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return ((coordinates - le) * scale) @ rot.T


def _bernstein_class(x: np.ndarray, n_weights: int) -> np.ndarray:
    """C(x) B_i(x) for i = 0..n_weights-1: (len(x), n_weights); x < 0 taken as 0."""
    x = np.maximum(x, 0.0)
    order = n_weights - 1
    i = np.arange(n_weights)
    c = np.sqrt(x) * (1 - x)
    binom = np.array([comb(order, k) for k in i], dtype=float)
    return (c[:, None] * binom[None, :]) * x[:, None] ** i[None, :] * (1 - x[:, None]) ** (order - i)[None, :]


def _leading_edge_mode(x: np.ndarray, n_weights: int) -> np.ndarray:
    return x * np.maximum(1 - x, 0.0) ** (n_weights + 0.5)


def kulfan_surfaces(kulfan: dict, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """y_upper(x), y_lower(x) [chords] of a Kulfan airfoil at stations x [chords]."""
    n = len(kulfan["upper_weights"])
    basis = _bernstein_class(x, n)
    le = kulfan["leading_edge_weight"] * _leading_edge_mode(x, n)
    half_te = x * kulfan["TE_thickness"] / 2
    y_upper = basis @ np.asarray(kulfan["upper_weights"]) + half_te + le
    y_lower = basis @ np.asarray(kulfan["lower_weights"]) - half_te + le
    return y_upper, y_lower


def fit_kulfan(coordinates: np.ndarray, n_weights: int = N_WEIGHTS) -> dict:
    """Kulfan parameters that best fit a normalised contour (Selig order, (n, 2)) in least squares.

    Points up to the one of least x belong to the upper surface.  The surfaces
    are linear in all 2 n_weights + 2 parameters, so this is one linear
    least-squares solve; a negative trailing-edge thickness is refitted with
    TE_thickness = 0.
    """
    x, y = coordinates[:, 0], coordinates[:, 1]
    is_upper = (np.arange(len(x)) <= np.argmin(x))[:, None]
    basis = _bernstein_class(x, n_weights)
    a = np.hstack([
        np.where(is_upper, 0.0, basis),
        np.where(is_upper, basis, 0.0),
        _leading_edge_mode(x, n_weights)[:, None],
        np.where(is_upper, x[:, None] / 2, -x[:, None] / 2),
    ])
    b = y
    sol = np.linalg.lstsq(a, b, rcond=None)[0]
    te = sol[-1]
    if te < 0:
        sol = np.append(np.linalg.lstsq(a[:, :-1], b, rcond=None)[0], 0.0)
        te = 0.0
    return {
        "lower_weights": sol[:n_weights],
        "upper_weights": sol[n_weights : 2 * n_weights],
        "leading_edge_weight": float(sol[-2]),
        "TE_thickness": float(te),
    }


def naca4_kulfan(name: str, n_weights: int = N_WEIGHTS) -> dict:
    """Kulfan parameters (NeuralFoil's input dict) of a NACA 4-digit section such as 'naca4412'."""
    contour = normalize(selig_coordinates(*naca4_surfaces(*parse_naca4(name))))
    return fit_kulfan(contour, n_weights)
