"""Stage 2b, geodesics and cuts (host numpy/scipy): heat-method distances on the operators of
:mod:`jghks.operators` (:mod:`~jghks.geodesics.heat`), and meshes cut by geodesic discs or
planes with their vertex maps (:mod:`~jghks.geodesics.cuts`); which distance
(:mod:`~jghks.geodesics.methods`: ours, or potpourri3d's where installed).
"""

from .cuts import keep_halfspace as keep_halfspace, remove_disc as remove_disc
from .cuts import submesh as submesh
from .heat import HeatGeodesics as HeatGeodesics
from .methods import Heat as Heat, Potpourri3D as Potpourri3D, default_method as default_method
from .methods import geodesic_distance as geodesic_distance
