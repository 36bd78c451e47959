"""Horseshoe-vortex kernels (Biot-Savart on the bound segments and legs, the Trefftz plane),
shared by the real panels, their y mirror and their ground images."""
from __future__ import annotations

from winglap.aero import xp
from winglap.aero.vlm.ops import FOUR_PI, TWO_PI, _cols, _colvec, _Ops, _rowscale

_REAL = [(False, False, 1.0), (True, False, -1.0)]  # (y mirror, ground image, circulation sign)
_IMAGE = [(False, True, -1.0), (True, True, 1.0)]



class _Sources:
    """A set of bound-line nodes (one lifting line per row) and the panels between them.

    x, y, z: node coordinates (vectors); qa, qb: node indices of each panel's
    ends; deta: panel widths in eta; ell(mirror, ground) -> the bound vector per
    unit d_eta of the image (all panels are parallel: hs, hsT, hsD are scalars); or, with
    ``ell_p`` = (lx, ly, lz), vectors over the panels, each panel's own bound vector per unit
    d_eta (the endplates' sources, :mod:`.endplate`).
    """

    def __init__(self, x, y, z, qa, qb, deta, hs, hsT, hsD, ell_p=None):
        self.x, self.y, self.z = x, y, z
        self.qa, self.qb, self.deta = qa, qb, deta
        self.hs, self.hsT, self.hsD = hs, hsT, hsD
        self.ell_p = ell_p

    def ell(self, mirror: bool, ground: bool):
        if self.ell_p is not None:
            lx, ly, lz = self.ell_p
            return lx, (-ly if mirror else ly), (-lz if ground else lz)
        return self.hsT, (-self.hs if mirror else self.hs), (self.hsD if ground else -self.hsD)


def _diffs(ops: _Ops, tx, ty, tz, src: _Sources, h2):
    """Target-minus-node differences for the real nodes, their y mirror and ground images."""
    dx = ops.outer_sub(tx, src.x)
    dy = {False: ops.outer_sub(ty, src.y), True: ops.outer_sub(ty, -src.y)}
    dz = {False: ops.outer_sub(tz, src.z)}
    if h2 is not None:
        dz[True] = ops.outer_sub(tz, h2 - src.z)
    return dx, dy, dz


def _normalwash(ops: _Ops, diffs, src: _Sources, images, n):
    """Normal velocity n . V at the targets per unit circulation of each source horseshoe.

    Horseshoe: semi-infinite leg from +inf (along x) to node a, bound a -> b, leg
    b -> +inf.  Bound segment (Biot-Savart, a = P - A, b = P - B):
    V = (a x b)(|a| + |b|) / (|a||b| (|a||b| + a.b)) / 4 pi, with a x b = l x a
    (l = B - A) and a.b = (|a|^2 + |b|^2 - |l|^2) / 2, so that only per-node
    quantities and one triple product per node are needed.  Leg from A to +inf:
    V = (x^ x a) / (|a| (|a| - a_x)) / 4 pi.
    """
    n_x, n_y, n_z = n
    dx, dyv, dzv = diffs
    nt = dx.shape[0]
    dx2 = dx * dx
    l2 = _colvec(ops, ops.const(src.deta**2), nt)
    dc = _colvec(ops, ops.const(src.deta / FOUR_PI), nt)
    legs = 0.0
    bound = 0.0
    for mirror, ground, sgn in images:
        ay, az = dyv[mirror], dzv[ground]
        na2 = dx2 + ay * ay + az * az
        na = xp.sqrt(na2)
        legs = legs + sgn * (_rowscale(ops, n_z, ay) - _rowscale(ops, n_y, az)) / (na * (na - dx))
        lx, ly, lz = src.ell(mirror, ground)
        if src.ell_p is None:
            ell2 = lx * lx + ly * ly + lz * lz
            # (a x b) . n = d_eta a . (n x l)
            mx = n_y * lz - n_z * ly
            my = n_z * lx - n_x * lz
            mz = n_x * ly - n_y * lx
            trip = _cols(ops, _rowscale(ops, mx, dx) + _rowscale(ops, my, ay) + _rowscale(ops, mz, az), src.qa)
        else:  # each panel its own bound vector: the triple product at its node a
            ell2 = _colvec(ops, lx * lx + ly * ly + lz * lz, nt)
            LX, LY, LZ = (_colvec(ops, v, nt) for v in (lx, ly, lz))
            mx = _rowscale(ops, n_y, LZ) - _rowscale(ops, n_z, LY)
            my = _rowscale(ops, n_z, LX) - _rowscale(ops, n_x, LZ)
            mz = _rowscale(ops, n_x, LY) - _rowscale(ops, n_y, LX)
            trip = mx * _cols(ops, dx, src.qa) + my * _cols(ops, ay, src.qa) + mz * _cols(ops, az, src.qa)
        Na, Nb = _cols(ops, na, src.qa), _cols(ops, na, src.qb)
        ab = 0.5 * (_cols(ops, na2, src.qa) + _cols(ops, na2, src.qb) - l2 * ell2)
        nab = Na * Nb
        bound = bound + sgn * (trip * dc) * (Na + Nb) / (nab * (nab + ab))
    return bound + (_cols(ops, legs, src.qb) - _cols(ops, legs, src.qa)) * (1.0 / FOUR_PI)


def _bound_u(ops: _Ops, diffs, src: _Sources, images):
    """x-velocity at the targets per unit circulation, from the bound segments only."""
    dx, dyv, dzv = diffs
    nt = dx.shape[0]
    dx2 = dx * dx
    l2 = _colvec(ops, ops.const(src.deta**2), nt)
    dc = _colvec(ops, ops.const(src.deta / FOUR_PI), nt)
    u = 0.0
    for mirror, ground, sgn in images:
        ay, az = dyv[mirror], dzv[ground]
        na2 = dx2 + ay * ay + az * az
        na = xp.sqrt(na2)
        lx, ly, lz = src.ell(mirror, ground)
        if src.ell_p is None:
            ell2 = lx * lx + ly * ly + lz * lz
            cx = _cols(ops, ly * az - lz * ay, src.qa)  # (l x a)_x per unit d_eta
        else:
            ell2 = _colvec(ops, lx * lx + ly * ly + lz * lz, nt)
            cx = _colvec(ops, ly, nt) * _cols(ops, az, src.qa) - _colvec(ops, lz, nt) * _cols(ops, ay, src.qa)
        Na, Nb = _cols(ops, na, src.qa), _cols(ops, na, src.qb)
        ab = 0.5 * (_cols(ops, na2, src.qa) + _cols(ops, na2, src.qb) - l2 * ell2)
        nab = Na * Nb
        u = u + sgn * (cx * dc) * (Na + Nb) / (nab * (nab + ab))
    return u


def _trefftz_wash(ops: _Ops, diffs, src: _Sources, images, cosG, sinG):
    """Trefftz-plane normal-wash per unit circulation: the legs as 2-D line vortices.

    A line vortex along +x at the origin induces (v, w) = G (-z, y) / (2 pi r^2);
    the sheet normal is (sin G, cos G) in (y, z) (scalars, or vectors over the targets).
    """
    _, dyv, dzv = diffs
    w = 0.0
    for mirror, ground, sgn in images:
        ay, az = dyv[mirror], dzv[ground]
        w = w + sgn * (_rowscale(ops, cosG, ay) - _rowscale(ops, sinG, az)) / (ay * ay + az * az)
    return (_cols(ops, w, src.qb) - _cols(ops, w, src.qa)) * (1.0 / TWO_PI)
