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


def shard_map(f, *, mesh, in_specs, out_specs):
    """``jax.shard_map`` without its replication / varying-axis type check: the kernels' loops
    carry per-device blocks that the check cannot type the same way on every jax release (the
    keyword is ``check_rep`` up to 0.6 and ``check_vma`` after). Results are per device, as
    the specs say; the check only guards against specs that claim replication wrongly."""
    import inspect

    params = inspect.signature(jax.shard_map).parameters
    flag = "check_vma" if "check_vma" in params else "check_rep"
    return jax.shard_map(f, mesh=mesh, in_specs=in_specs, out_specs=out_specs, **{flag: False})
