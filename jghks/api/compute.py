"""One call from a mesh to every signature: what the ``jghks compute`` command writes."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, Iterable

import jax
import jax.numpy as jnp
import numpy as np
import scipy

from .._jax import x64
from .._version import __version__
from ..bridge.geometry import host_dtype
from ..bridge.padding import Buckets
from ..kernels.result import Signatures
from ..kernels.signatures import DEFAULT_CHUNK, time_scales
from ..mesh import Mesh
from ..options import DEFAULT_HODGE0
from ..operators.laplacians import free_dofs, resolve_hodge0
from ..spectra import spectra01, spectrum0, spectrum1
from . import resources
from .zero_modes import all_zero_message1, refuse_all_zero0
from ..options import (
    BC0_CHOICES, BC1_CHOICES, HODGE0_DIAGONAL, HODGE1_KINDS,
    OUTPUT_KEYS as OUTPUT_KEYS, paired_bc0,
)
from ..bridge.batching import Warmer, pad_inputs, signatures_padded
from ..mesh.container import as_mesh, takes_mesh


def mesh_hash(mesh: Mesh) -> str:
    """SHA-256 of the vertex positions (float64) and faces (int64): identifies the input
    (:attr:`jghks.Mesh.sha256`)."""
    return mesh.sha256


@takes_mesh
def spectra(mesh: Mesh, k: int = 100, *, bc0: str = "neumann", bc1: str = "absolute",
            hodge0: str = DEFAULT_HODGE0, hodge1_stiffness: str = "whitney",
            progress: Callable[[str], None] | None = None, timings: bool = False):
    """The Delta0 and Delta1 spectra (k pairs each, fewer on tiny meshes) as a pair.

    Delta1 reuses Delta0 for its exact part when the boundary conditions pair up (Neumann with
    absolute, Dirichlet with relative) and the Whitney star is on both sides: that needs
    k + beta0 Delta0 pairs (the zero modes give no exact form), of which the first k are kept.
    With ``timings``, also returns the seconds spent on each; for the joint solve the Delta0
    time is None and the Delta1 time covers both (the two parts run side by side).
    """
    say = progress or (lambda msg: None)
    hodge0 = resolve_hodge0(mesh, hodge0)
    k0, k1 = min(k, len(free_dofs(mesh, 0, bc0))), min(k, mesh.n_edges)
    shared = hodge1_stiffness == "whitney" and bc0 == paired_bc0(bc1)
    t = time.perf_counter()
    if shared:  # one joint solve: Delta0 is Delta1's exact part
        say(f"Delta0 and Delta1 spectra: {k0} eigenpairs of {mesh.n_verts} vertices ({bc0}), "
            f"{k1} of {mesh.n_edges} edges ({bc1})")
        s0, s1 = spectra01(mesh, k0, k1, bc=bc1, hodge0=hodge0)
        t0, t1 = None, time.perf_counter() - t  # the two parts overlap: one time for both
    else:
        say(f"Delta0 spectrum: {k0} eigenpairs of {mesh.n_verts} vertices ({bc0})")
        s0 = spectrum0(mesh, k0, bc=bc0, hodge0=hodge0)
        t0 = time.perf_counter() - t
        say(f"Delta1 spectrum: {k1} eigenpairs of {mesh.n_edges} edges ({bc1})")
        t = time.perf_counter()
        s1 = spectrum1(mesh, k1, bc=bc1, hodge0=hodge0, hodge1_stiffness=hodge1_stiffness)
        t1 = time.perf_counter() - t
    return (s0, s1, (t0, t1)) if timings else (s0, s1)


@takes_mesh
def compute_signatures(
    mesh: Mesh,
    k: int = 100,
    ts: np.ndarray | None = None,
    *,
    n_times: int = 100,
    bc0: str = "neumann",
    bc1: str = "absolute",
    hodge0: str = DEFAULT_HODGE0,
    hodge1_stiffness: str = "whitney",
    shared_times: bool = False,
    chunk: int | None = DEFAULT_CHUNK,
    progress: Callable[[str], None] | None = None,
    memory_limit: float | None = None,
    buckets: Buckets = Buckets(),
) -> Signatures:
    """Spectra of Delta0 and Delta1, HKS and GHKS of one mesh: a :class:`jghks.Signatures` of
    NumPy arrays (float64) with the spectra, the mesh arrays and the metadata. Its fields are
    the primary arrays; the raw, normalized and per-vertex signatures are its properties
    (``result.hks``, ``result.ghks.det``, ``result.ghks_vertex.trace``), and
    ``result[key]`` gives any key of a result file (:data:`OUTPUT_KEYS`).

    ``ts``: a (t,) array of time scales for both signatures; or None, and ``n_times`` time
    scales for each by the Sun et al. rule on its own spectrum (:func:`jghks.time_scales`):
    ``ts`` for the GHKS from Delta1, ``hks_ts`` for the HKS from Delta0 (as pyFM and Sun et al.
    do); ``shared_times=True`` gives the HKS Delta1's grid, so that the two can be compared at
    the same t. Computed in float64 (x64 switched on for these calls only). Keys: see
    :data:`OUTPUT_KEYS`.

    Every parameter is checked before any solve, with one ValueError each: k in
    [1, degrees of freedom], time scales positive and finite, option values known, and the
    memory estimate (:mod:`jghks.api.resources`) within ``memory_limit`` bytes (default: the memory
    this machine has available; ``float('inf')`` skips the check).

    Disconnected meshes: each component contributes its own zero modes (beta0 of Delta0, its
    harmonic forms to Delta1); the count rule for ``ts`` uses the smallest *nonzero* Delta1
    eigenvalue over all components, so the zero modes do not shift it. The signatures of small
    components are then sampled at the time scales of the largest; to study one component, cut
    the mesh first (:func:`jghks.largest_component`, ``--largest-component``).

    The kernels run on inputs padded to ``buckets`` (:class:`jghks.Buckets`), so that meshes of
    similar size share one compiled program (and, in ``jghks batch``, its persistent cache);
    padding changes no value beyond round-off.
    """
    say = progress or (lambda msg: None)
    _check_parameters(mesh, k, bc0, bc1, hodge0, hodge1_stiffness, chunk)
    ts, n_times = check_times(ts, n_times)
    if not isinstance(shared_times, (bool, np.bool_)):
        raise ValueError(f"shared_times must be True or False, got {shared_times!r}")
    need = resources.check_fits(mesh.n_verts, mesh.n_edges, mesh.n_faces, k, n_times,
                                chunk=chunk, limit=memory_limit, name=mesh.name)
    say(f"memory estimate {resources.gib(need)}")
    if ts is None and bc1 == "absolute" and k <= mesh.betti1:
        raise ValueError(all_zero_message1(mesh, k))  # known from the topology: do not solve
    if ts is None and not shared_times:  # the HKS's own rule, on Delta0: likewise
        refuse_all_zero0(mesh, k, bc0)
    hodge0 = resolve_hodge0(mesh, hodge0)
    k0, k1 = min(k, len(free_dofs(mesh, 0, bc0))), min(k, mesh.n_edges)
    # the kernels' program compiles on the other core while the host solves the spectra
    with Warmer([mesh], k=k, n_times=n_times, buckets=buckets, dtype=jnp.float64, chunk=chunk,
                x64=True) as warmer:
        s0, s1, (t0, t1) = spectra(mesh, k, bc0=bc0, bc1=bc1, hodge0=hodge0,
                                   hodge1_stiffness=hodge1_stiffness, progress=say, timings=True)
        say(f"signatures: kernels on {mesh.n_faces} faces")
        t = time.perf_counter()
        warmer.wait(mesh)
    if ts is None and not np.any(s1.evals > 1e-6 / mesh.total_area):  # lam_1 ~ 1/area
        raise ValueError(all_zero_message1(mesh, k1))
    with x64():
        # padded to the size bucket: meshes of similar size share one compiled program
        inputs = pad_inputs(mesh, s0, s1, k=k, buckets=buckets, dtype=jnp.float64)
        res = signatures_padded(inputs, *time_grids(inputs, ts, n_times, shared_times),
                                chunk=chunk)
        if np.any(np.asarray(res.ts) <= 0) or np.any(np.asarray(res.hks_ts) <= 0):
            raise ValueError("time scales must be positive")
        res = res.replace(evals0=s0.evals, evals1=s1.evals, **mesh_arrays(mesh))
    t2 = time.perf_counter() - t
    meta = {
        **provenance(mesh),
        "parameters": {"k": k, "k0": k0, "k1": k1, "bc0": bc0, "bc1": bc1,
                       "hodge0": hodge0, "hodge1_stiffness": hodge1_stiffness,
                       "n_times": int(len(res.ts)), "shared_times": bool(shared_times)},
        "spectrum0": s0.info.to_dict(),
        "spectrum1": s1.info.to_dict(),
        "seconds": ({"spectra": t1} if t0 is None else {"spectrum0": t0, "spectrum1": t1})
        | {"signatures": t2},
    }
    return res.replace(metadata=json.dumps(meta, default=str))


def provenance(mesh: Mesh) -> dict:
    """The metadata every result carries: library versions and the mesh (hash, topology,
    repairs)."""
    return {
        "jghks": __version__, "numpy": np.__version__, "scipy": scipy.__version__,
        "jax": jax.__version__, "python": platform.python_version(),
        "mesh": {"name": mesh.name, "sha256": mesh_hash(mesh), "n_verts": mesh.n_verts,
                 "n_faces": mesh.n_faces, "genus": mesh.genus, "betti1": mesh.betti1,
                 "boundary_loops": mesh.n_boundary_loops, "components": mesh.n_components,
                 "repairs": list(mesh.repairs)},
    }


def mesh_arrays(mesh: Mesh) -> dict[str, np.ndarray]:
    """``verts``, ``faces``, ``areas`` and the maps back to the input, as every result has."""
    return {"verts": mesh.verts, "faces": mesh.faces, "areas": mesh.areas,
            "vertex_map": np.arange(mesh.n_verts) if mesh.vertex_map is None else mesh.vertex_map,
            "face_map": np.arange(mesh.n_faces) if mesh.face_map is None else mesh.face_map}


def signatures_batch(items: Iterable, ts=None, *, n_times: int = 100, k: int = 100,
                     buckets: Buckets = Buckets(),
                     chunk: int | None = DEFAULT_CHUNK, dtype=None, shared_times: bool = False,
                     **spectra_options) -> list[Signatures]:
    """HKS and GHKS of many meshes, one :class:`jghks.Signatures` each (NumPy arrays of the
    real sizes), with one compiled program per size bucket instead of one per mesh.

    Args:
        items: :class:`jghks.Mesh` objects (their spectra are solved here, k pairs each, with
            ``spectra_options`` as in :func:`jghks.api.compute.spectra`), or
            ``(mesh, spectrum0, spectrum1)`` triples.
        ts: one (t,) array of time scales shared by every mesh (what matching needs); or
            None, and each mesh gets ``n_times`` time scales by the Sun et al. rule on its own
            spectra (the GHKS on Delta1's, the HKS on Delta0's, or both on Delta1's with
            ``shared_times``).
        k: eigenpairs per spectrum; spectra with fewer (tiny meshes) are padded to k.
        buckets: the size buckets (:class:`jghks.Buckets`).
        dtype: float type of the computation (default: JAX's default, float32 unless x64).
    """
    ts, n_times = check_times(ts, n_times)
    items = [item if isinstance(item, (tuple, list)) else as_mesh(item) for item in items]
    items = [(as_mesh(item[0]), *item[1:]) if isinstance(item, (tuple, list)) else item
             for item in items]
    meshes = [item if isinstance(item, Mesh) else item[0] for item in items]
    out = []
    # each bucket's program compiles in the background while the host solves spectra
    # (only when there are spectra to solve: given spectra leave nothing to overlap with)
    solving = any(isinstance(item, Mesh) for item in items)
    with Warmer([m for m, item in zip(meshes, items) if solving and _k_of(item, k) == k], k=k,
                n_times=n_times, buckets=buckets, dtype=dtype, chunk=chunk,
                x64=host_dtype(dtype) == np.float64) as warmer:
        for mesh, item in zip(meshes, items):
            if isinstance(item, Mesh):
                s0, s1 = spectra(item, k, **spectra_options)
            else:
                _, s0, s1 = item
            inputs = pad_inputs(mesh, s0, s1, k=max(k, s0.k, s1.k), buckets=buckets,
                                dtype=dtype)
            warmer.wait(mesh)
            out.append(signatures_padded(inputs, *time_grids(inputs, ts, n_times, shared_times),
                                         chunk=chunk))
    return out


def _k_of(item, k: int) -> int:
    """The padded k of an item (more than k only for given spectra with more pairs)."""
    return k if isinstance(item, Mesh) else max(k, item[1].k, item[2].k)


_OPTIONS = {
    "bc0": BC0_CHOICES,
    "bc1": BC1_CHOICES,
    "hodge0": HODGE0_DIAGONAL,  # and "whitney" for the HKS alone
    "hodge1_stiffness": HODGE1_KINDS,
}


def _check_parameters(mesh, k, bc0, bc1, hodge0, hodge1_stiffness, chunk,
                      hks_only: bool = False) -> None:
    """One clear ValueError per bad parameter, before anything is solved. ``hks_only``: Delta0
    alone (no Delta1 check; hodge0='whitney', the P1 mass, allowed)."""
    for opt, value in (("bc0", bc0), ("bc1", bc1), ("hodge0", hodge0),
                       ("hodge1_stiffness", hodge1_stiffness)):
        if value not in _OPTIONS[opt] and not (hks_only and opt == "hodge0"
                                               and value == "whitney"):
            raise ValueError(f"{opt} must be one of {list(_OPTIONS[opt])}, got {value!r}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be a whole number >= 1, got {k!r}")
    n0 = len(free_dofs(mesh, 0, bc0))
    n1 = n0 if hks_only else len(free_dofs(mesh, 1, bc1))
    for n, opt, bc, where, other in ((n0, "bc0", bc0, ("vertex", "vertices"), "bc0='neumann'"),
                                     (n1, "bc1", bc1, ("edge", "edges"), "bc1='absolute'")):
        if n == 0:
            raise ValueError(
                f"Delta{opt[-1]} with {opt}={bc!r} has no degrees of freedom on {mesh.name}: "
                f"every {where[0]} is on the boundary. Use {other}, or a mesh with interior "
                f"{where[1]}."
            )
    if k > min(n0, n1):
        which = "Delta0" if n0 <= n1 else "Delta1"
        raise ValueError(
            f"k={k} exceeds the {min(n0, n1)} degrees of freedom of {which} on {mesh.name} "
            f"({n0} for Delta0 with bc0={bc0!r}, {n1} for Delta1 with bc1={bc1!r}); use "
            f"k <= {min(n0, n1)}."
        )
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer))
                              or chunk < 1):
        raise ValueError(f"chunk must be None or a whole number >= 1, got {chunk!r}")


def check_times(ts, n_times) -> tuple[np.ndarray | None, int]:
    """``(ts, t)``: the (t,) time scales ``ts`` checked and sorted (float64), or None with
    ``t = n_times`` checked, when the Sun et al. rule is to make them from the spectra."""
    if ts is None:
        if isinstance(n_times, bool) or not isinstance(n_times, (int, np.integer)) or n_times < 1:
            raise ValueError(f"n_times must be a whole number >= 1, got {n_times!r}")
        return None, int(n_times)
    if np.ndim(ts) == 0:
        raise ValueError(f"ts is an array of time scales, got the number {ts!r}; for that many "
                         f"time scales by the Sun et al. rule pass n_times={ts!r}")
    arr = np.asarray(ts, dtype=np.float64)
    if arr.ndim != 1 or len(arr) == 0:
        raise ValueError(f"ts must be a non-empty 1-D array of time scales, got shape {arr.shape}")
    bad = ~np.isfinite(arr) | (arr <= 0)
    if bad.any():
        raise ValueError(f"time scales must be positive and finite; {bad.sum()} are not "
                         f"(first: {arr[bad][:3].tolist()})")
    return np.sort(arr), len(arr)


def time_grids(item, ts, n_times: int, shared_times: bool = False):
    """The (t,) time scales of the GHKS and of the HKS for one (padded) item: ``ts`` for both,
    or, with ``ts`` None, ``n_times`` by the Sun et al. rule (:func:`jghks.time_scales`, zero
    modes skipped) on the Delta1 spectrum and on the Delta0 one (Delta1's for both with
    ``shared_times``). The one place where a count becomes time scales; padded pairs repeat
    the largest eigenvalue, so the rule gives the unpadded spectrum's grid."""
    if ts is not None:
        grid = jax.device_put(np.asarray(ts, item.spec1.evecs.dtype))
        return grid, grid
    g = time_scales(item.spec1.evals, n_times, scale=_scale(item.spec1))
    return g, (g if shared_times else time_scales(item.spec0.evals, n_times,
                                                  scale=_scale(item.spec0)))


def _scale(spec):
    """The pencil's scale that ``spec`` was solved with (zero modes are judged against it), as
    a 0-d array of its eigenvalues' type; None when its record has none."""
    scale = spec.info.scale if spec.info is not None else None
    return None if scale is None else np.asarray(scale, spec.evals.dtype)


