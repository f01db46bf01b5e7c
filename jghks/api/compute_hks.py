"""The HKS alone: the Delta0 spectrum and the heat kernel signature, no Delta1 solve (``jghks
compute --hks-only``; what pyFM and LaPy users compute, in their conventions: ``hodge0=
"barycentric"`` is pyFM's and LaPy's ``lump=True`` mass, ``"whitney"`` LaPy's ``lump=False``)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable

import jax
import numpy as np

from .._jax import x64
from ..options import DEFAULT_HODGE0
from ..kernels.result import Signatures
from ..kernels.signatures import heat_trace, hks_scaled, time_scales
from ..mesh import Mesh
from ..mesh.container import takes_mesh
from ..operators.laplacians import free_dofs, resolve_hodge0
from ..spectra import spectrum0
from . import resources
from .compute import _check_parameters, check_times, mesh_arrays, provenance
from .zero_modes import refuse_all_zero0


@takes_mesh
def compute_hks(mesh: Mesh, k: int = 100, ts: np.ndarray | None = None, *, n_times: int = 100,
                bc0: str = "neumann",
                hodge0: str = DEFAULT_HODGE0, progress: Callable[[str], None] | None = None,
                memory_limit: float | None = None) -> Signatures:
    """Delta0 spectrum and HKS (raw and scaled): a :class:`jghks.Signatures` of NumPy arrays,
    in float64, with no GHKS fields.

    ``ts``: a (t,) array of time scales, or None and ``n_times`` of them by the Sun et al. rule
    on the Delta0 spectrum (as pyFM's ``auto_HKS``). Keys: ``evals0``, ``hks_ts``, ``hks``,
    ``hks_scaled``, ``verts``, ``faces``, ``areas``, ``vertex_map``, ``face_map``,
    ``metadata`` (those of :func:`jghks.compute_signatures` that do not need Delta1).
    """
    say = progress or (lambda msg: None)
    _check_parameters(mesh, k, bc0, "absolute", hodge0, "whitney", None, hks_only=True)
    ts, n_times = check_times(ts, n_times)
    need = resources.check_fits(mesh.n_verts, mesh.n_edges, mesh.n_faces, k, n_times,
                                chunk=None, limit=memory_limit, name=mesh.name)
    say(f"memory estimate {resources.gib(need)}")
    if ts is None:
        refuse_all_zero0(mesh, k, bc0)  # known from the topology: do not solve
    hodge0 = hodge0 if hodge0 == "whitney" else resolve_hodge0(mesh, hodge0)
    k0 = min(k, len(free_dofs(mesh, 0, bc0)))
    t = time.perf_counter()
    say(f"Delta0 spectrum: {k0} eigenpairs of {mesh.n_verts} vertices ({bc0})")
    s0 = spectrum0(mesh, k0, bc=bc0, hodge0=hodge0)
    t0, t = time.perf_counter() - t, time.perf_counter()
    with x64():
        evals, evecs = jax.device_put(s0.evals), jax.device_put(s0.evecs)
        hks_ts = (time_scales(evals, n_times, scale=s0.info.scale) if ts is None
                  else jax.device_put(ts))
        res = Signatures(evals0=s0.evals, hks_ts=np.asarray(hks_ts),
                         hks_scaled=np.asarray(hks_scaled(evals, evecs, hks_ts)),
                         hks_trace=np.asarray(heat_trace(evals, hks_ts)), **mesh_arrays(mesh))
    meta = {**provenance(mesh),
            "parameters": {"k": k, "k0": k0, "bc0": bc0, "hodge0": hodge0,
                           "n_times": int(len(res.hks_ts)), "hks_only": True},
            "spectrum0": s0.info.to_dict(),
            "seconds": {"spectrum0": t0, "signatures": time.perf_counter() - t}}
    return res.replace(metadata=json.dumps(meta, default=str))
