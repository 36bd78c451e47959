"""JAX set up once for winglap: 64-bit floats and a persistent compilation cache.

Every module that uses JAX calls :func:`configure` after importing it.  The cache
keeps XLA's compiled programs on disk, so a second process that builds the same
program (the shooting simulator's lap, the viscous model's Jacobian) loads it
instead of compiling it again: ``$WINGLAP_CACHE_DIR/jax`` if that variable is set,
else ``~/.cache/winglap/jax``.  A cache folder that cannot be created only costs
the compile.
"""
from __future__ import annotations

import functools
from pathlib import Path

from winglap.cache import cache_dir


def jax_cache_dir() -> Path:
    """``$WINGLAP_CACHE_DIR/jax`` if that variable is set, else ``~/.cache/winglap/jax``."""
    return cache_dir("jax")


@functools.lru_cache(maxsize=None)
def configure():
    """Import JAX, switch it to 64-bit floats and to winglap's compilation cache; returns ``jax``."""
    import jax

    jax.config.update("jax_enable_x64", True)
    try:
        path = jax_cache_dir()
        path.mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", str(path))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    except OSError:
        pass
    return jax
