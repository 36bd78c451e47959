"""The bundled synthetic circuits.

All are counter-clockwise, start at the origin heading east on their main
straight, use clothoid transitions into and out of every arc (continuous
curvature), have constant half-widths of 6 m (12 m wide) and are closed
exactly by solving for two (or three) straight lengths with
:func:`tracks.builder.build` -- the free straights are marked below.

* ``synthetic-3100``   3100 m, ten 90-degree corners of 70 m radius, straights 60-470 m.
* ``synthetic-power``  1500-m main straight, 25-35 m radius corners at its ends, ~3.5 km.
* ``synthetic-twisty`` eighteen 15-40 m radius corners, straights <= ~240 m, ~2.1 km.
* ``synthetic-sweepers`` high-speed 180-500 m radius sweepers, ~4.9 km.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable

from .builder import Segment, Straight, build, corner
from .track import Track, TrackError

__all__ = ["bundled_names", "synthetic", "HALF_WIDTH_M", "NATIVE_DS_M"]

HALF_WIDTH_M = 6.0  # constant half-width of the synthetic circuits [m]
NATIVE_DS_M = 1.0  # default node spacing of the synthetic circuits [m]


class _Free(Straight):
    """Marker: a straight whose length is solved to close the loop."""


def _layout(*parts: Segment | list[Segment]) -> tuple[list[Segment], list[tuple[int, str]]]:
    """Flatten parts (segments or corners) into segments and the closing parameters."""
    segs: list[Segment] = []
    closing = []
    for part in parts:
        for seg in part if isinstance(part, list) else [part]:
            if isinstance(seg, _Free):
                closing.append((len(segs), "length"))
                seg = Straight(seg.length)
            segs.append(seg)
    return segs, closing


def _c(angle: float, direction: str = "left", r: float = 70.0, t: float = 25.0) -> list[Segment]:
    return corner(r, angle, direction, t)  # type: ignore[arg-type]


def _synthetic_3100():
    # Ten 70-m corners (7 left, 3 right); main, east-side and infield straights are solved,
    # the last one for the 3100-m length.
    segs, closing = _layout(
        _Free(450), _c(90), _Free(150), _c(90), Straight(100), _c(90, "right"), Straight(80),
        _c(90), Straight(150), _c(90), _Free(100), _c(90), Straight(100), _c(90, "right"),
        Straight(60), _c(90, "right"), Straight(150), _c(90), Straight(60), _c(90),
    )
    return segs, closing, 3100.0


def _synthetic_power():
    # 1500-m main straight between a slow double-90 (R 25 m) and a slow 90 (R 30 m);
    # back straight with a fast kink and a 45+45 (R 35 m) complex.
    t = 15.0
    segs, closing = _layout(
        Straight(1500), _c(90, r=25, t=t), Straight(150), _c(90, r=25, t=t), _Free(600),
        _c(30, "right", r=60, t=t), Straight(60), _c(30, r=60, t=t), Straight(400),
        _c(45, r=35, t=t), Straight(150), _c(45, r=35, t=t), _Free(100), _c(90, r=30, t=t),
    )
    return segs, closing, None


def _synthetic_twisty():
    # Esses, hairpins (R 15 m) and short straights; no straight longer than ~240 m.
    t = 10.0
    segs, closing = _layout(
        _Free(100), _c(40, r=30, t=t), Straight(30), _c(80, "right", r=30, t=t), Straight(30),
        _c(40, r=30, t=t), Straight(60), _c(60, "right", r=20, t=t), Straight(40), _c(150, r=15, t=t),
        Straight(60), _c(90, "right", r=20, t=t), Straight(80), _c(90, r=25, t=t), Straight(60),
        _c(60, "right", r=20, t=t), Straight(50), _c(120, r=15, t=t), Straight(80),
        _c(45, "right", r=40, t=t), Straight(50), _c(75, r=30, t=t), Straight(80),
        _c(30, "right", r=40, t=t), Straight(30), _c(60, r=25, t=t), Straight(40),
        _c(30, "right", r=40, t=t), Straight(60), _c(45, r=25, t=t), Straight(40),
        _c(90, "right", r=20, t=t), Straight(60), _c(135, r=15, t=t), _Free(100),
        _c(45, "right", r=35, t=t), Straight(50), _c(135, r=20, t=t),
    )
    return segs, closing, None


def _synthetic_sweepers():
    # Large-radius (180-500 m) sweepers with 60-m transitions and short straights.
    t = 60.0
    segs, closing = _layout(
        _Free(200), _c(25, "right", r=400, t=t), Straight(100), _c(85, r=250, t=t), Straight(100),
        _c(45, r=300, t=t), Straight(100), _c(30, "right", r=400, t=t), _Free(80), _c(105, r=200, t=t),
        Straight(150), _c(30, r=350, t=t), Straight(80), _c(40, "right", r=300, t=t), Straight(100),
        _c(100, r=180, t=t), Straight(100), _c(20, "right", r=500, t=t), Straight(50),
        _c(20, r=500, t=t), Straight(100), _c(90, r=220, t=t),
    )
    return segs, closing, None


_DESIGNS: dict[str, Callable] = {
    "synthetic-3100": _synthetic_3100,
    "synthetic-power": _synthetic_power,
    "synthetic-twisty": _synthetic_twisty,
    "synthetic-sweepers": _synthetic_sweepers,
}


def bundled_names() -> list[str]:
    """Names of the bundled synthetic circuits."""
    return list(_DESIGNS)


@lru_cache(maxsize=32)
def synthetic(name: str, ds: float | None = None) -> Track:
    """Build the bundled circuit ``name`` with node spacing ~``ds`` [m] (default 1 m)."""
    if name not in _DESIGNS:
        raise TrackError(f"unknown synthetic track {name!r}; bundled: {', '.join(_DESIGNS)}")
    segs, closing, length = _DESIGNS[name]()
    return build(
        segs,
        name=name,
        ds=NATIVE_DS_M if ds is None else ds,
        half_width=HALF_WIDTH_M,
        closing=closing,
        length=length,
        meta={"half_width_m": HALF_WIDTH_M},
    )
