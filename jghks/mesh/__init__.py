"""Stage 1, meshes (host numpy/scipy): the validated container, reading files, diagnosis and
repair of defective input, and meshes built in code.

- :mod:`~jghks.mesh.topology`, :mod:`~jghks.mesh.geometry`: free functions of ``faces`` (and
  ``verts``) that everything else calls, valid meshes or not;
- :mod:`~jghks.mesh.container`: :class:`Mesh`, arrays plus cached derived quantities;
- :mod:`~jghks.mesh.repair`, :mod:`~jghks.mesh.io`, :mod:`~jghks.mesh.diagnose`: repair,
  reading (:func:`load_mesh`) and :func:`check_mesh`;
- :mod:`~jghks.mesh.shapes`: squares, spheres, tori with known spectra.
"""

from .container import Mesh as Mesh, MeshWarning as MeshWarning, as_mesh as as_mesh
from .container import takes_mesh as takes_mesh
from .diagnose import MeshReport as MeshReport, check_mesh as check_mesh
from .io import RawMesh as RawMesh, load_mesh as load_mesh, read_raw as read_raw
from .repair import (
    RepairWarning as RepairWarning,
    largest_component as largest_component,
    repair_arrays as repair_arrays,
)
