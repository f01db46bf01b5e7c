"""Stage 2b, geodesics and cuts (host numpy/scipy): heat-method distances on the operators of
:mod:`jghks.operators` (:mod:`~jghks.geodesics.heat`), and meshes cut by geodesic discs or
planes with their vertex maps (:mod:`~jghks.geodesics.cuts`).
"""

from .cuts import keep_halfspace as keep_halfspace, remove_disc as remove_disc
from .cuts import submesh as submesh
from .heat import HeatGeodesics as HeatGeodesics, geodesic_distance as geodesic_distance
