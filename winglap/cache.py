"""winglap's cache on disk: one folder per kind of entry (compiled NLPs, compiled node functions,
minimum-curvature lines, JAX programs) below ``$WINGLAP_CACHE_DIR`` if that variable is set, else
below ``~/.cache/winglap``."""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir"]


def cache_dir(kind: str) -> Path:
    """``$WINGLAP_CACHE_DIR/<kind>`` if that variable is set, else ``~/.cache/winglap/<kind>``."""
    base = os.environ.get("WINGLAP_CACHE_DIR")
    return (Path(base) if base else Path.home() / ".cache" / "winglap") / kind
