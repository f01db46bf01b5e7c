"""Stage 4b, functional maps (pure JAX): the map from descriptors with Laplacian commutativity
and the orientation term, point-to-point conversion, ZoomOut (:mod:`~jghks.fmaps.maps`), and
descriptor weights fitted through the map (:mod:`~jghks.fmaps.fit`). Inputs are this library's
spectra and descriptors (:mod:`jghks.kernels`); no torch.
"""

from .maps import Energy as Energy
from .maps import coefficients as coefficients
from .maps import functional_map as functional_map
from .maps import map_from_pointwise as map_from_pointwise
from .maps import multiplication_operators as multiplication_operators
from .maps import normalize as normalize
from .maps import orientation_operators as orientation_operators
from .maps import pointwise_map as pointwise_map
from .maps import zoomout as zoomout
