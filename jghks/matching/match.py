"""Matching two meshes with functional maps, end to end: spectra, descriptors, the map, ZoomOut
(:func:`match_meshes`); the pieces (:class:`Prepared`, :func:`shared_grids`, :func:`fmap_inputs`,
:func:`point_map`) are what ``experiments/fmaps.py`` runs on TOSCA against pyFM.

Descriptor families, on one shared set of time scales and energies (from a reference shape's
spectra, so that the two shapes' descriptors compare):

- ``"wks"``: the WKS, 100 energies (pyFM's rule; every other one is used, as pyFM does);
- ``"hks"``: log HKS at 16 time scales;
- ``"gwks"``: log 1-form wave kernel invariants (smaller, larger, trace, det) at 16 energies;
- ``"ghks"``: log GHKS invariants at 16 time scales; both averaged from faces to vertices.

Everything here after the spectra runs on the host in NumPy (float64, nothing compiled): the
grids, the descriptors (the formulas of :mod:`jghks.kernels`, whose JAX kernels stay the
differentiable path, e.g. for :mod:`jghks.matching.fit`), the operators, the functional map and
ZoomOut (:mod:`jghks.matching.fmaps`'s ``*_host`` functions).
"""

from __future__ import annotations

from collections.abc import Mapping

import jax.numpy as jnp
import numpy as np

from .._jax import x64
from . import fmaps as fm
from ..kernels import signatures as sig
from ..bridge.geometry import face_geometry
from ..mesh.container import as_mesh
from ..operators.dec import dual_areas

K_EIG, K_FIT, K_ZOOM = 128, 35, 110
#: The fewest eigenpairs match_meshes works with: the constant and three more.
MIN_K_EIG = 4
#: The energy used by :func:`match_meshes` (chosen on training pairs: experiments/README.md).
ENERGY = fm.Energy(descr=1.0, lap=0.1, dcomm=0.1, orient=0.1)
FAMILIES = ("wks", "hks", "gwks", "ghks")
#: The families made of the Delta1 spectrum (1-forms).
ONE_FORM = ("gwks", "ghks")
#: Farthest-point samples per shape that ZoomOut's intermediate steps map; None: every vertex.
#: The default maps every vertex, which gives the device ZoomOut's maps exactly. On the 12
#: TOSCA test pairs of experiments/fmaps.py, 1000 and 2000 samples raised ZoomOut's mean
#: error (HKS 0.0201 -> 0.0216 and 0.0206, HKS+GHKS 0.0297 -> 0.0313 and 0.0306) and lowered
#: the share within 0.05 and the AUC (experiments/results/fmaps_zoom_samples.md), so they are
#: not the default.
ZOOM_SAMPLES = None


def shared_grids(s0, s1=None, n_times: int = 16):
    """(HKS times, GHKS times, WKS energies and sigma, GWKS energies and sigma) from one shape's
    Delta0 and Delta1 spectra, NumPy: the rules of :func:`jghks.kernels.signatures.time_scales`
    and :func:`jghks.kernels.wave.wks_energies`; without ``s1`` (a Delta0-only match) the two
    1-form grids are None."""
    e0 = np.asarray(s0.evals, np.float64)
    e1 = None if s1 is None else np.asarray(s1.evals, np.float64)
    return (time_scales_host(e0, n_times, s0.info.scale),
            None if s1 is None else time_scales_host(e1, n_times, s1.info.scale),
            wks_energies_host(e0, 100), None if s1 is None else wks_energies_host(e1, n_times))


def time_scales_host(evals, n: int, scale=None, rtol: float = 1e-8) -> np.ndarray:
    """:func:`jghks.kernels.signatures.time_scales` in NumPy: (n,) log-spaced between
    4 ln 10 / lam_max and 4 ln 10 / lam_min over the eigenvalues above ``rtol * scale``. Where
    that rule has no answer (no such eigenvalue, or a NaN) the JAX function raises its
    ValueError."""
    lam = np.asarray(evals, np.float64)
    zero = rtol * (lam.max() if scale is None else float(scale))
    nonzero = lam > zero
    if np.isnan(lam).any() or not nonzero.any():
        sig.time_scales(jnp.asarray(lam), n, rtol, scale)  # raises
    c = 4.0 * np.log(10.0)
    return np.exp(np.linspace(np.log(c / lam[nonzero].max()), np.log(c / lam[nonzero].min()), n))


def wks_energies_host(evals, n: int = 100, rtol: float = 1e-8) -> tuple[np.ndarray, float]:
    """:func:`jghks.kernels.wave.wks_energies` in NumPy: (n,) energies and sigma."""
    lam = np.asarray(evals, np.float64)
    lam_max = lam.max()
    e_min = np.log(np.min(np.where(lam > rtol * lam_max, lam, lam_max)))
    e_max = np.log(lam_max)
    sigma = 7.0 * (e_max - e_min) / n
    return np.linspace(e_min + 2 * sigma, e_max - 2 * sigma, n), float(sigma)


def needs_delta1(descriptors) -> bool:
    """Whether the descriptor families need the Delta1 spectrum (the 1-form ones do)."""
    return any(d in ONE_FORM for d in descriptors)


class _Families(Mapping):
    """A Prepared mesh's descriptor families by name, each computed on first access."""

    def __init__(self, prepared):
        self._p, self._done = prepared, {}

    def __getitem__(self, name):
        if name not in FAMILIES:
            raise KeyError(name)
        if name not in self._done:
            self._done[name] = self._p._family(name)
        return self._done[name]

    def __iter__(self):
        return iter(FAMILIES)

    def __len__(self):
        return len(FAMILIES)


class Prepared:
    """One mesh: its Delta0 basis, vertex mass, face geometry and descriptor families (v, c),
    NumPy float64 arrays (the geometry: :func:`jghks.face_geometry`'s JAX arrays).

    The families are computed when first asked for (``families[name]``), each once: an HKS
    match computes neither the WKS nor the 1-form families. ``s1`` (the Delta1 spectrum) may
    be None when no 1-form family will be asked for."""

    def __init__(self, mesh, s0, s1, grids, hodge0: str = "mixed"):
        self.mesh = mesh
        self.evals0, self.evecs0 = (np.asarray(x, np.float64) for x in (s0.evals, s0.evecs))
        self.mass = np.asarray(dual_areas(mesh, hodge0), np.float64)
        self.geometry = face_geometry(mesh, jnp.float64)
        self._s1, self._grids, self._vectors = s1, grids, None
        self.families = _Families(self)

    def _family(self, name: str) -> np.ndarray:
        ts0, ts1, (en0, sg0), grid1 = self._grids
        with fm._one_blas_thread():  # small products (k <= 128)
            sq = self.evecs0 * self.evecs0
            if name == "wks":
                return sq @ wave_weights_host(self.evals0, en0, sg0).T
            if name == "hks":
                return log_transform_host(sq @ heat_weights_host(self.evals0, ts0).T)
            if self._s1 is None or grid1 is None:
                raise ValueError(f"the {name!r} descriptors need the Delta1 spectrum and grids")
            ev1 = np.asarray(self._s1.evals, np.float64)
            W = (heat_weights_host(ev1, ts1) if name == "ghks"
                 else wave_weights_host(ev1, *grid1))
            per_face = spectral_invariants_host(W, self.whitney_vectors())  # (f, 4, t)
            mesh = self.mesh
            return log_transform_host(face_to_vertex_host(
                per_face.reshape(mesh.n_faces, -1), mesh.faces, mesh.areas, mesh.n_verts))

    def whitney_vectors(self) -> np.ndarray:
        """(f, 2, k) the Delta1 eigenforms' Whitney vectors at the barycenters, face-major
        (:func:`jghks.kernels.signatures.whitney_by_face` in NumPy), computed once."""
        if self._vectors is None:
            g = self.geometry
            grads = np.asarray(g.grads, np.float64)
            D = (np.roll(grads, -1, axis=1) - grads) * (
                np.asarray(g.face_signs, np.float64)[..., None] / 3.0)  # (f, 3, 2)
            rows = np.asarray(self._s1.evecs, np.float64)[np.asarray(g.face_edges)]  # (f, 3, k)
            self._vectors = np.matmul(D.transpose(0, 2, 1), rows)  # sum_j D[f, j, a] rows[f, j]
        return self._vectors

    def descriptors(self, parts) -> np.ndarray:
        """(v, c) the families ``parts`` side by side (every other WKS energy), each channel of
        unit L2 norm on this mesh."""
        cols = [self.families[p][:, ::2] if p == "wks" else self.families[p] for p in parts]
        F = np.concatenate(cols, axis=1)
        norms = np.sqrt(np.sum(self.mass[:, None] * F * F, axis=0, keepdims=True))
        return F / np.maximum(norms, np.finfo(F.dtype).tiny)


# ---------------------------------------------------------------------- descriptors, NumPy
def heat_weights_host(evals, ts) -> np.ndarray:
    """(t, k) exp(-lam_i t) (:func:`jghks.kernels.signatures.heat_weights`)."""
    return np.exp(-np.outer(ts, evals))


def wave_weights_host(evals, energies, sigma, rtol: float = 1e-8) -> np.ndarray:
    """(n, k) the normalized band-pass weights of the wave kernel, 0 for zero eigenvalues
    (:func:`jghks.kernels.wave.wave_weights`)."""
    lam = np.asarray(evals, np.float64)
    nonzero = lam > rtol * lam.max()
    logs = np.log(np.where(nonzero, lam, 1.0))
    W = np.exp(-((np.asarray(energies)[:, None] - logs[None, :]) ** 2) / (2 * sigma * sigma))
    W = np.where(nonzero[None, :], W, 0.0)
    return W / np.maximum(W.sum(axis=1, keepdims=True), np.finfo(W.dtype).tiny)


def spectral_invariants_host(W, vectors) -> np.ndarray:
    """(f, 4, t) the invariants (smaller, larger, trace, det: the fields of
    :class:`jghks.kernels.signatures.Invariants`) of sum_i W[t, i] v_i(f) v_i(f)^T from
    face-major vectors (f, 2, k): :func:`jghks.kernels.signatures.spectral_invariants` in
    NumPy (face-major), one product (f, k) @ (k, t) for each of the three distinct entries
    and the same closed form (:func:`jghks.kernels.signatures._invariants3`)."""
    x, y = vectors[:, 0], vectors[:, 1]
    Wt = np.ascontiguousarray(np.asarray(W, np.float64).T)  # (k, t)
    a, b, c = (x * x) @ Wt, (x * y) @ Wt, (y * y) @ Wt  # (f, t) each
    half = 0.5 * (a - c)
    rr = half * half + b * b
    r = np.sqrt(np.where(rr > 0, rr, 0.0))
    m = 0.5 * (a + c)
    larger = m + r
    raw_det = a * c - b * b
    tol = (Wt.shape[0] + 2) * np.finfo(raw_det.dtype).eps * (np.abs(a * c) + b * b)
    det = np.where((raw_det < 0) & (raw_det >= -tol), 0.0, raw_det)
    psd = (det >= 0) & (larger > 0)
    smaller = np.where(psd, det / np.where(psd, larger, 1.0), m - r)
    return np.stack([smaller, larger, a + c, det], axis=1)


def face_to_vertex_host(values, faces, areas, n_verts: int) -> np.ndarray:
    """(v, c) the (f, c) per-face ``values`` averaged over each vertex's faces, weighted by
    area (0 at a vertex with no face of positive area): the transpose of
    :func:`jghks.kernels.signatures.face_to_vertex`."""
    import scipy.sparse as sp

    faces = np.asarray(faces)
    w = np.repeat(np.asarray(areas, np.float64), 3)
    corner = faces.reshape(-1)
    M = sp.csr_matrix((w, (corner, np.repeat(np.arange(len(faces)), 3))),
                      shape=(n_verts, len(faces)))
    den = np.bincount(corner, w, minlength=n_verts)
    num = M @ np.asarray(values)  # (v, c)
    return np.where(den[:, None] > 0, num / np.where(den > 0, den, 1.0)[:, None], 0.0)


def log_transform_host(D, floor: float = 1e-12) -> np.ndarray:
    """:func:`jghks.kernels.descriptors.log_transform` in NumPy: log of each channel floored
    at ``floor`` times its mean absolute value."""
    scale = np.mean(np.abs(D), axis=0, keepdims=True)
    return np.log(np.maximum(D, floor * scale))


def fmap_inputs(p1: Prepared, p2: Prepared, parts, weights=None, k: int = K_FIT):
    """(F1, F2, Phi1, Phi2, A, B): descriptors (times ``weights``, one per channel), bases and
    coefficients Phi^T diag(m) F, NumPy, for :func:`jghks.matching.fmaps.functional_map` (or
    its host version)."""
    F1, F2 = p1.descriptors(parts), p2.descriptors(parts)
    if weights is not None:
        w = np.asarray(weights, np.float64)
        F1, F2 = F1 * w, F2 * w
    P1, P2 = p1.evecs0[:, :k], p2.evecs0[:, :k]
    with fm._one_blas_thread():
        A, B = P1.T @ (p1.mass[:, None] * F1), P2.T @ (p2.mass[:, None] * F2)
    return F1, F2, P1, P2, A, B


def point_map(p1: Prepared, p2: Prepared, parts, weights=None, energy: fm.Energy = ENERGY,
              k: int = K_FIT, k_zoom: int | None = K_ZOOM,
              samples: int | None = ZOOM_SAMPLES, zoomed_only: bool = False
              ) -> tuple[np.ndarray | None, np.ndarray]:
    """(T_21 from the functional map, T_21 after ZoomOut to ``k_zoom``; the first again when
    ``k_zoom`` is None): for every vertex of mesh 2, the vertex of mesh 1. ZoomOut runs on the
    host (:func:`jghks.matching.fmaps.zoomout_host`), as are the operators and the functional
    map (:func:`jghks.matching.fmaps.functional_map_host`); its intermediate steps from ``samples``
    farthest points of mesh 2 to as many of mesh 1 (None or at least a mesh's vertex count: all
    of its vertices; None gives :func:`jghks.matching.fmaps.zoomout`'s result); its last map is
    of every vertex to every vertex. ``zoomed_only``: the first map is not computed (None)."""
    F1, F2, P1, P2, A, B = (np.asarray(x) for x in fmap_inputs(p1, p2, parts, weights, k))
    g1, g2 = p1.geometry, p2.geometry
    # the operators and the map in NumPy (no compilation), the same math as their JAX versions
    dcomm = (fm.multiplication_operators_host(P1, p1.mass, F1),
             fm.multiplication_operators_host(P2, p2.mass, F2))
    orient = (fm.orientation_operators_host(P1, F1, g1.grads, g1.faces, g1.areas),
              fm.orientation_operators_host(P2, F2, g2.grads, g2.faces, g2.areas))
    C = fm.functional_map_host(A, B, p1.evals0[:k], p2.evals0[:k], energy, dcomm, orient)
    p2p = fm.pointwise_map_host(C, P1, P2) if k_zoom is None or not zoomed_only else None
    if k_zoom is None:
        return p2p, p2p

    def sample(mesh):
        return (None if samples is None or samples >= mesh.n_verts
                else farthest_points(mesh.verts, samples))

    _, zoomed = fm.zoomout_host(C, p1.evecs0[:, :k_zoom], p2.evecs0[:, :k_zoom], p2.mass,
                                k_zoom, step=5, rows=sample(p2.mesh), targets=sample(p1.mesh))
    return p2p, zoomed


def farthest_points(verts, n: int) -> np.ndarray:
    """(n,) vertex ids by farthest-point sampling in 3-D from vertex 0 (deterministic: the
    first of equally far vertices). One pass over the vertices a sample, in preallocated
    buffers (2000 of TOSCA's 5000-vertex cat: 0.03 s)."""
    v = np.asarray(verts, np.float64)
    x = np.ascontiguousarray(v.T)  # (3, nv): a coordinate a row
    ids = np.zeros(n, np.int64)
    d = np.full(len(v), np.inf)  # squared distance to the nearest sample so far
    diff, sq = np.empty_like(x), np.empty(len(v))
    i = 0
    for j in range(n):
        ids[j] = i
        np.subtract(x, x[:, i:i + 1], out=diff)
        np.multiply(diff, diff, out=diff)
        np.add(diff[0], diff[1], out=sq)
        np.add(sq, diff[2], out=sq)
        np.minimum(d, sq, out=d)
        i = int(np.argmax(d))
    return ids


#: match_meshes's default descriptors: the HKS with the GHKS (see :func:`match_meshes`).
DEFAULT_DESCRIPTORS = ("hks", "ghks")


def match_meshes(mesh1, mesh2, descriptors=DEFAULT_DESCRIPTORS, *, zoomout: bool = True,
                 k_eig: int = K_EIG) -> np.ndarray:
    """(v2,) for every vertex of ``mesh2``, the vertex of ``mesh1`` it corresponds to: the
    functional map of ``descriptors`` (families of the module docstring) refined by ZoomOut.
    The default, the HKS with the GHKS: the HKS alone, though the most accurate on the 12
    TOSCA test pairs of experiments/README.md, swaps left and right legs on symmetric shapes
    (unseen human pairs: 5 of 12, mean error 0.086-0.114 of sqrt(area) against 0.013-0.036
    with the mirror accepted), which HKS+GHKS, like the other 1-form families, does on none;
    ``("hks",)`` is the faster choice (Delta0 alone) where left and right do not matter.
    Both shapes are scaled to unit area first (the descriptors' time scales and the
    functional map's eigenvalues are then comparable: a copy twice the size matches as the
    copy does); their Delta0 and Delta1 spectra (``k_eig`` pairs) are solved here.

    Refused with a ValueError: ``k_eig`` below :data:`MIN_K_EIG` (the constant and three more,
    the fewest that place a vertex in 3-D; ``k_eig=1`` mapped every vertex to vertex 0), or a
    mesh with no more vertices than the functional map's basis (min(K_FIT, k_eig)): the basis is
    then complete and the map rests on descriptors that a tiny mesh does not separate."""
    from ..api.compute import spectra
    from ..spectra import spectrum0

    mesh1, mesh2 = as_mesh(mesh1), as_mesh(mesh2)
    unknown = set(descriptors) - set(FAMILIES)
    if unknown or not descriptors:
        raise ValueError(f"descriptors must be among {FAMILIES}, got {descriptors!r}")
    _check_sizes(mesh1, mesh2, k_eig)
    mesh1, mesh2 = unit_area(mesh1), unit_area(mesh2)
    with x64():
        if needs_delta1(descriptors):
            s = [spectra(m, k_eig) for m in (mesh1, mesh2)]
        else:  # Delta0 alone: the HKS and WKS need no Delta1
            s = [(spectrum0(m, k_eig), None) for m in (mesh1, mesh2)]
        grids = shared_grids(*s[0])
        p1, p2 = (Prepared(m, s0, s1, grids) for m, (s0, s1) in zip((mesh1, mesh2), s))
        k_zoom = min(K_ZOOM, k_eig, len(p1.evals0), len(p2.evals0)) if zoomout else None
        return point_map(p1, p2, tuple(descriptors), k_zoom=k_zoom, zoomed_only=True)[1]


def unit_area(mesh):
    """``mesh`` scaled about the origin to total area 1 (the same vertices and faces, so a
    point map of the scaled meshes is one of the originals)."""
    area = mesh.total_area
    if not (np.isfinite(area) and area > 0):
        raise ValueError(f"{mesh.name} has total area {area!r}: it cannot be scaled to unit area")
    return type(mesh).from_arrays(np.asarray(mesh.verts, np.float64) / np.sqrt(area),
                                  mesh.faces, name=mesh.name)


def _check_sizes(mesh1, mesh2, k_eig) -> None:
    """One ValueError when ``k_eig`` or the meshes' sizes cannot give a point map."""
    if isinstance(k_eig, bool) or not isinstance(k_eig, (int, np.integer)) or k_eig < MIN_K_EIG:
        raise ValueError(f"match_meshes: k_eig must be a whole number >= {MIN_K_EIG} (the "
                         f"constant and three more eigenfunctions), got {k_eig!r}")
    k = min(K_FIT, int(k_eig))
    for which, mesh in (("mesh1", mesh1), ("mesh2", mesh2)):
        if mesh.n_verts <= k:
            raise ValueError(
                f"match_meshes: {which} ({mesh.name}) has {mesh.n_verts} vertices; a functional "
                f"map of {k} basis functions needs more than {k} on each mesh (lower k_eig, "
                f"at least {MIN_K_EIG}, or use finer meshes)")
