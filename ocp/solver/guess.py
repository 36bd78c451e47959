"""The cold start of a lap solve: the quasi-steady state of the car along a line of the track.

The line is the centre line or the minimum-curvature line (:func:`minimum_curvature_offset`),
the classic first guess of a racing line (F. Braghin, F. Cheli, S. Melzi, E. Sabbioni, "Race
driver model", Computers & Structures 86(13-14), 2008; A. Heilmeier et al., "Minimum curvature
trajectory planning and control for an autonomous race car", Vehicle System Dynamics 58(10),
2020): the line through the track's width that bends least, which is close to the minimum-time
line wherever the car is limited by its grip in the corners.

The minimum-curvature line of a grid (0.5-1 s at 2000 nodes) is kept on disk,
``$WINGLAP_CACHE_DIR/lines`` (default ``~/.cache/winglap/lines``), under the SHA-256 of its
inputs (the curvature, the step, the bounds, CasADi's version): a later process with the same
track, grid and car reads the same numbers instead of solving the QPs again.
"""
from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from winglap.cache import cache_dir
from winglap.ocp.car import vehicle
from winglap.ocp.car.params import CarParams
from winglap.ocp.car.qss import qss_lap


#: The lines a cold guess can follow.
LINES = ("centre", "min-curvature")


def minimum_curvature_offset(kappa: np.ndarray, h: float, n_lo: np.ndarray, n_hi: np.ndarray,
                             relinearise: int = 2) -> np.ndarray:
    """The lateral offset n [m] (left positive) of the minimum-curvature line of a closed track.

    The line's curvature, to first order in n and its slope, is kappa + kappa^2 n + n'' (a line
    at the offset n of a centre line of curvature kappa); the least-squares problem
    min sum_k (that curvature at node k)^2 over the nodes spaced ``h`` [m], within the bounds
    ``n_lo`` <= n <= ``n_hi``, is solved as a box-constrained QP (periodic second
    differences; a sparse active-set QP).  ``relinearise`` more solves replace kappa by the
    curvature of the centre line bent to the last line (the line's exact curvature, :func:`line_geometry`, less its n'' term),
    as the iterated minimum-curvature problem of Heilmeier et al. does.  The result is kept on
    disk under the hash of the inputs (the module's docstring).
    """
    kappa = np.asarray(kappa, float)
    lo, hi = np.asarray(n_lo, float), np.asarray(n_hi, float)
    path = _line_cache_file(kappa, h, lo, hi, relinearise)
    try:
        n = np.load(path, allow_pickle=False)
        if n.shape == kappa.shape and np.all(np.isfinite(n)):
            return n
    except (OSError, ValueError):  # not cached yet, or an unreadable entry: solve it
        pass
    n = _minimum_curvature_offset(kappa, h, lo, hi, relinearise)
    _store(path, n)
    return n


def _line_cache_file(kappa, h, lo, hi, relinearise) -> Path:
    import casadi as ca

    key = hashlib.sha256()
    for a in (kappa, np.array([h, relinearise], float), lo, hi):
        key.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    key.update(f"min-curvature 1, casadi {ca.__version__}".encode())
    return cache_dir("lines") / f"{key.hexdigest()[:32]}.npy"


_store_failed: list = []


def _store(path: Path, n: np.ndarray) -> None:
    """Write the line through a temporary file renamed into place; a cache that cannot be written
    is said once on stderr (the solve goes on)."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".line-", suffix=".npy", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            np.save(f, n, allow_pickle=False)
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None and os.path.exists(tmp):  # a write that failed half-way leaves nothing
            os.unlink(tmp)
        if not _store_failed:
            _store_failed.append(path)
            print(f"winglap: the minimum-curvature line is not cached ({path.parent}: {exc.strerror or exc})",
                  file=sys.stderr, flush=True)


def _minimum_curvature_offset(kappa, h, lo, hi, relinearise):
    N = kappa.size
    idx = np.arange(N)
    D2 = sp.csr_matrix((np.tile([1.0, -2.0, 1.0], N),
                        (np.repeat(idx, 3), np.stack([(idx - 1) % N, idx, (idx + 1) % N], 1).ravel())),
                       shape=(N, N)) / (h * h)
    A = (D2 + sp.diags(kappa**2)).tocsc()
    # a trace of n^2 (a thousandth of what the curvature's own n term weighs): unique without curvature
    H = (A.T @ A + sp.eye(N) * (1e-3 * np.mean(kappa**4) + 1e-12 / h**4)).tocsc()
    n = np.zeros(N)
    k_eff = kappa
    for it in range(1 + max(relinearise, 0)):
        if it:
            k_line, _, _ = line_geometry(kappa, h, n)
            k_eff = k_line - (D2 @ n) - kappa**2 * n  # what the linear model misses of the line's curvature
        n = _box_qp(H, A.T @ k_eff, lo, hi, n)
    return np.clip(n, lo, hi)


def _box_qp(H, g, lo, hi, x0):
    """argmin 0.5 x' H x + g' x over lo <= x <= hi (H sparse, positive definite): CasADi's
    sparse active-set QP solver (qrqp)."""
    import casadi as ca

    Hc = ca.DM(ca.Sparsity(H.shape[0], H.shape[1], H.indptr.tolist(), H.indices.tolist()), H.data)
    qp = ca.conic("line", "qrqp", {"h": Hc.sparsity(), "a": ca.Sparsity(0, H.shape[0])},
                  {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": True,
                   "max_iter": 10 * H.shape[0]})
    sol = qp(h=Hc, g=g, lbx=lo, ubx=hi, x0=np.clip(x0, lo, hi), lba=np.zeros(0), uba=np.zeros(0))
    return np.asarray(sol["x"]).ravel()


def line_geometry(kappa: np.ndarray, h: float, n: np.ndarray):
    """The line at offset ``n`` [m] from a closed centre line of curvature ``kappa``, nodes spaced
    ``h`` [m] along the centre line: (its curvature [1/m], its heading relative to the centre
    line [rad], its length per metre of centre line [-]) at every node."""
    dn = (np.roll(n, -1) - np.roll(n, 1)) / (2 * h)
    along = 1.0 - n * kappa
    chi = np.arctan2(dn, along)  # the line's heading to the centre line's tangent
    stretch = np.hypot(along, dn)
    # heading of the line = centre heading + chi: its derivative per metre of line
    dchi = np.angle(np.exp(1j * (np.roll(chi, -1) - np.roll(chi, 1)))) / (2 * h)
    return (kappa + dchi) / stretch, chi, stretch


def _minimum_curvature_line(tr):
    """(n, heading, curvature, arc length at the nodes, length) of the minimum-curvature line of
    transcription ``tr`` within its lateral bounds.  It depends on the grid and the bounds alone,
    not on the design or the friction margin, so it is solved once per transcription and kept
    on it (every cold guess, restart and raced entry of its solves reuses it)."""
    cached = tr.__dict__.get("_minimum_curvature_line")
    if cached is None:
        X_lo, _, _ = tr.unpack(tr.lbx)
        X_hi, _, _ = tr.unpack(tr.ubx)
        n = minimum_curvature_offset(tr.kappa, tr.h, X_lo[0], X_hi[0])
        kap, chi, stretch = line_geometry(np.asarray(tr.kappa, float), tr.h, n)
        seg = tr.h * 0.5 * (stretch + np.roll(stretch, -1))  # node k to k+1 along the line
        cached = (n, chi, kap, np.r_[0.0, np.cumsum(seg)[:-1]], float(np.sum(seg)))
        tr.__dict__["_minimum_curvature_line"] = cached
    return cached


def quasi_steady_guess(tr, car: CarParams, length: float, aero, friction_margin: float = 0.9,
                       line: str = "centre"):
    """Physical states (5, N) and controls (2, N) of the quasi-steady lap of transcription ``tr``
    (lap ``length`` [m]) with car aero ``aero`` (CLA, CDA, beta_f), on the centre line or, with
    ``line="min-curvature"``, on the minimum-curvature line (:func:`minimum_curvature_offset`)
    within the lateral bounds of the NLP.

    The speed profile is the forward-backward point-mass lap along the line (with downforce,
    drag, power and the friction margin ``friction_margin``); at every node the side slip,
    steer and longitudinal command are then solved (Newton, on the same vehicle model) so that
    the car is in quasi-steady equilibrium: yaw rate v times the line's curvature, no side-slip
    or yaw acceleration, and the longitudinal acceleration of the speed profile.
    """
    if line not in LINES:
        raise ValueError(f"unknown guess line {line!r}: one of {', '.join(LINES)}")
    CLA, CDA, beta = float(aero.CLA), float(aero.CDA), float(aero.beta_f)
    if line == "centre":
        n, chi, kap = np.zeros(tr.N), np.zeros(tr.N), np.asarray(tr.kappa, float)
        s_line, length_line = tr.s, length
    else:
        n, chi, kap, s_line, length_line = _minimum_curvature_line(tr)
    q = qss_lap(car, s_line, kap, length_line, CLA, CDA, beta, friction_margin)
    v, r = q.v, q.v * kap
    y = np.vstack([np.zeros(tr.N), np.clip(car.wheelbase * kap, -car.delta_max, car.delta_max),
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
    # on a bent line the velocity points along it: heading = the line's heading less the
    # side-slip angle (the centre line's guess keeps the heading of the centre line)
    xi = chi - np.arctan2(y[0], v) if line != "centre" else np.zeros(tr.N)
    X = np.vstack([n, xi, v, y[0], r])
    U = np.vstack([y[1], y[2]])
    return X, U
