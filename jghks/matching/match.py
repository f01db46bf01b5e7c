"""Matching two meshes with functional maps, end to end: spectra, descriptors, the map, ZoomOut
(:func:`match_meshes`); the pieces (:class:`Prepared`, :func:`shared_grids`, :func:`fmap_inputs`,
:func:`point_map`) are what ``experiments/fmaps.py`` runs on TOSCA against pyFM.

Descriptor families, on one shared set of time scales and energies (from a reference shape's
spectra, so that the two shapes' descriptors compare):

- ``"wks"``: the WKS, 100 energies (pyFM's rule; every other one is used, as pyFM does);
- ``"hks"``: log HKS at 16 time scales;
- ``"gwks"``: log 1-form wave kernel invariants (smaller, larger, trace, det) at 16 energies;
- ``"ghks"``: log GHKS invariants at 16 time scales; both averaged from faces to vertices.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._jax import x64
from . import fmaps as fm
from ..kernels import descriptors as dsc
from ..kernels import signatures as sig
from ..kernels import wave
from ..bridge.geometry import face_geometry
from ..mesh.container import as_mesh
from ..operators.dec import dual_areas

K_EIG, K_FIT, K_ZOOM = 128, 35, 110
#: The fewest eigenpairs match_meshes works with: the constant and three more.
MIN_K_EIG = 4
#: The energy used by :func:`match_meshes` (chosen on training pairs: experiments/README.md).
ENERGY = fm.Energy(descr=1.0, lap=0.1, dcomm=0.1, orient=0.1)
FAMILIES = ("wks", "hks", "gwks", "ghks")


def shared_grids(s0, s1, n_times: int = 16):
    """(HKS times, GHKS times, WKS energies and sigma, GWKS energies and sigma) from one shape's
    Delta0 and Delta1 spectra."""
    e0, e1 = jnp.asarray(s0.evals), jnp.asarray(s1.evals)
    return (sig.time_scales(e0, n_times, scale=s0.info.scale),
            sig.time_scales(e1, n_times, scale=s1.info.scale),
            wave.wks_energies(e0, 100), wave.wks_energies(e1, n_times))


class Prepared:
    """One mesh: its Delta0 basis, vertex mass, face geometry and descriptor families (v, c)."""

    def __init__(self, mesh, s0, s1, grids, hodge0: str = "mixed"):
        self.mesh = mesh
        self.evals0, self.evecs0 = jnp.asarray(s0.evals), jnp.asarray(s0.evecs)
        self.mass = jnp.asarray(dual_areas(mesh, hodge0))
        g = face_geometry(mesh, jnp.float64)
        self.geometry = g
        ev1 = jnp.asarray(s1.evals)
        vec = sig.whitney_vectors(jnp.asarray(s1.evecs), g)
        areas = jnp.asarray(mesh.areas)
        ts0, ts1, (en0, sg0), (en1, sg1) = grids
        gw = wave.gwks_invariants(ev1, vec, en1, sg1)
        gwks = sig.face_to_vertex(jnp.concatenate(list(gw)), g).T
        self.families = {
            "wks": wave.wks(self.evals0, self.evecs0, en0, sg0).T,
            "hks": dsc.log_transform(dsc.hks_descriptor(self.evals0, self.evecs0, ts0)),
            "gwks": dsc.log_transform(gwks),
            "ghks": dsc.log_transform(dsc.ghks_descriptor(ev1, vec, g.faces, areas, ts1,
                                                          n_verts=mesh.n_verts)),
        }

    def descriptors(self, parts) -> jnp.ndarray:
        """(v, c) the families ``parts`` side by side (every other WKS energy), each channel of
        unit L2 norm on this mesh."""
        cols = [self.families[p][:, ::2] if p == "wks" else self.families[p] for p in parts]
        return fm.normalize(jnp.concatenate(cols, axis=1), self.mass)


def fmap_inputs(p1: Prepared, p2: Prepared, parts, weights=None, k: int = K_FIT):
    """(F1, F2, Phi1, Phi2, A, B): descriptors (times ``weights``, one per channel), bases and
    coefficients, for :func:`jghks.matching.fmaps.functional_map`."""
    F1, F2 = p1.descriptors(parts), p2.descriptors(parts)
    if weights is not None:
        F1, F2 = F1 * weights, F2 * weights
    P1, P2 = p1.evecs0[:, :k], p2.evecs0[:, :k]
    return F1, F2, P1, P2, fm.coefficients(P1, p1.mass, F1), fm.coefficients(P2, p2.mass, F2)


def point_map(p1: Prepared, p2: Prepared, parts, weights=None, energy: fm.Energy = ENERGY,
              k: int = K_FIT, k_zoom: int | None = K_ZOOM) -> tuple[np.ndarray, np.ndarray]:
    """(T_21 from the functional map, T_21 after ZoomOut to ``k_zoom``; the first again when
    ``k_zoom`` is None): for every vertex of mesh 2, the vertex of mesh 1."""
    F1, F2, P1, P2, A, B = fmap_inputs(p1, p2, parts, weights, k)
    g1, g2 = p1.geometry, p2.geometry
    dcomm = (fm.multiplication_operators(P1, p1.mass, F1),
             fm.multiplication_operators(P2, p2.mass, F2))
    orient = (fm.orientation_operators(P1, F1, g1.grads, g1.faces, g1.areas),
              fm.orientation_operators(P2, F2, g2.grads, g2.faces, g2.areas))
    C = fm.functional_map(A, B, p1.evals0[:k], p2.evals0[:k], energy, dcomm, orient)
    p2p = np.asarray(fm.pointwise_map(C, P1, P2))
    if k_zoom is None:
        return p2p, p2p
    _, zoomed = fm.zoomout(C, p1.evecs0, p2.evecs0, p2.mass, k_zoom, step=5)
    return p2p, np.asarray(zoomed)


def match_meshes(mesh1, mesh2, descriptors=("hks",), *, zoomout: bool = True,
                 k_eig: int = K_EIG) -> np.ndarray:
    """(v2,) for every vertex of ``mesh2``, the vertex of ``mesh1`` it corresponds to: the
    functional map of ``descriptors`` (families of the module docstring) refined by ZoomOut.
    The default, the HKS alone, was the most accurate on 12 TOSCA test pairs (mean error 0.021
    of sqrt(area) after ZoomOut, against 0.032 with HKS+GHKS, 0.022 with fitted WKS+GWKS and
    0.036 for pyFM: experiments/README.md).
    Both shapes are scaled to unit area first (the descriptors' time scales and the
    functional map's eigenvalues are then comparable: a copy twice the size matches as the
    copy does); their Delta0 and Delta1 spectra (``k_eig`` pairs) are solved here.

    Refused with a ValueError: ``k_eig`` below :data:`MIN_K_EIG` (the constant and three more,
    the fewest that place a vertex in 3-D; ``k_eig=1`` mapped every vertex to vertex 0), or a
    mesh with no more vertices than the functional map's basis (min(K_FIT, k_eig)): the basis is
    then complete and the map rests on descriptors that a tiny mesh does not separate."""
    from ..api.compute import spectra

    mesh1, mesh2 = as_mesh(mesh1), as_mesh(mesh2)
    unknown = set(descriptors) - set(FAMILIES)
    if unknown or not descriptors:
        raise ValueError(f"descriptors must be among {FAMILIES}, got {descriptors!r}")
    _check_sizes(mesh1, mesh2, k_eig)
    mesh1, mesh2 = unit_area(mesh1), unit_area(mesh2)
    with x64():
        s = [spectra(m, k_eig) for m in (mesh1, mesh2)]
        grids = shared_grids(*s[0])
        p1, p2 = (Prepared(m, s0, s1, grids) for m, (s0, s1) in zip((mesh1, mesh2), s))
        k_zoom = min(K_ZOOM, k_eig, len(p1.evals0), len(p2.evals0)) if zoomout else None
        return point_map(p1, p2, tuple(descriptors), k_zoom=k_zoom)[1]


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
