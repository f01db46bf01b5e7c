"""JAX version differences in one place (base module: imports nothing from the package)."""

from __future__ import annotations

import jax


def x64(enabled: bool = True):
    """A context in which JAX computes in float64 (or, with ``enabled=False``, in float32),
    leaving the global configuration alone: ``jax.enable_x64`` from jax 0.8, the
    ``jax.experimental`` spelling before."""
    if hasattr(jax, "enable_x64"):
        return jax.enable_x64(enabled)
    from jax.experimental import disable_x64, enable_x64

    return enable_x64() if enabled else disable_x64()
