"""Stage diff: spectra and signatures differentiable with respect to the vertex positions.

Static (host, built once from ``faces``): the :class:`Topology` (edges, incidence, boundary,
the kept degrees of freedom of each boundary condition, the sparsity patterns). Traced (JAX,
functions of ``verts``): the Hodge stars, the Delta0 / Delta1 stiffness and mass values
(:mod:`~jghks.diff.assembly`), the face geometry the GHKS kernels read
(:func:`face_geometry`), and the spectra (:func:`spectrum0`, :func:`spectrum1`: the certified
host solver forward, a custom VJP backward, :mod:`~jghks.diff.eigen`).
"""

from .assembly import laplacian0 as laplacian0, laplacian1 as laplacian1
from .eigen import ClusterWarning as ClusterWarning, pencil_eigh as pencil_eigh
from .geometry import dual_areas as dual_areas, face_geometry as face_geometry
from .spectra import spectrum0 as spectrum0, spectrum1 as spectrum1
from .topology import Topology as Topology
