"""Which geodesic distance, as small frozen option objects (``method=``):

- :class:`Heat`: the heat method on this library's operators (:class:`HeatGeodesics`); no
  dependency.
- :class:`Potpourri3D`: potpourri3d's heat method (Sharp & Crane's intrinsic Delaunay
  triangulation and mollified cotangents), ``pip install 'jghks[geodesics]'``.

:func:`default_method` is potpourri3d where it is installed, else :class:`Heat`: potpourri3d is
the more accurate. Against exact (MMP) geodesics (pygeodesic), mean error / largest distance,
five random sources each (``experiments/geodesics_accuracy.py``, its table in
experiments/README.md): see that table for each mesh; the matching experiments' geodesic errors
use :func:`default_method` and say which.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..mesh import Mesh
from ..mesh.container import as_mesh, takes_mesh
from .heat import HeatGeodesics, source_ids


@dataclasses.dataclass(frozen=True)
class Heat:
    """The heat method on our operators; ``t_factor`` times the squared mean edge length is the
    heat step (see :mod:`jghks.geodesics.heat` for why 10)."""

    t_factor: float = 10.0

    def solver(self, mesh) -> HeatGeodesics:
        return HeatGeodesics(mesh, self.t_factor)


@dataclasses.dataclass(frozen=True)
class Potpourri3D:
    """potpourri3d's ``MeshHeatMethodDistanceSolver`` (``t_coef`` scales its heat step;
    ``robust``: on an intrinsic Delaunay triangulation with mollification)."""

    t_coef: float = 1.0
    robust: bool = True

    def solver(self, mesh) -> _Potpourri3DSolver:
        return _Potpourri3DSolver(as_mesh(mesh), self)


class _Potpourri3DSolver:
    """``distance(sources)`` and ``from_each(vertices)`` like :class:`HeatGeodesics`."""

    def __init__(self, mesh: Mesh, method: Potpourri3D):
        try:
            import potpourri3d
        except ImportError:
            raise ImportError("Potpourri3D() needs potpourri3d: pip install "
                              "'jghks[geodesics]' (or use jghks.geodesics.Heat())") from None
        self.mesh = mesh
        self._solver = potpourri3d.MeshHeatMethodDistanceSolver(
            mesh.verts, mesh.faces, t_coef=method.t_coef, use_robust=method.robust)

    def distance(self, sources) -> np.ndarray:
        idx = np.unique(source_ids(sources, self.mesh.n_verts))
        if len(idx) == 0:
            raise ValueError("give at least one source vertex")
        if len(idx) == 1:
            return np.asarray(self._solver.compute_distance(int(idx[0])))
        return np.asarray(self._solver.compute_distance_multisource(idx.tolist()))

    def from_each(self, vertices) -> np.ndarray:
        vertices = source_ids(vertices, self.mesh.n_verts)
        return np.stack([self._solver.compute_distance(int(i)) for i in vertices])


def default_method() -> Heat | Potpourri3D:
    """:class:`Potpourri3D` where potpourri3d is installed, else :class:`Heat`."""
    try:
        import potpourri3d  # noqa: F401
    except ImportError:
        return Heat()
    return Potpourri3D()


@takes_mesh
def geodesic_distance(mesh: Mesh, sources, t_factor: float | None = None, *,
                      method: Heat | Potpourri3D | None = None) -> np.ndarray:
    """(v,) geodesic distance from each vertex to the nearest source vertex, by ``method``
    (default :func:`default_method`; ``t_factor`` is short for ``method=Heat(t_factor)``)."""
    if t_factor is not None:
        if method is not None:
            raise ValueError("give t_factor (the heat method's) or method, not both")
        method = Heat(t_factor)
    return (method or default_method()).solver(mesh).distance(sources)
