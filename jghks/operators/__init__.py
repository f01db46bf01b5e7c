"""Stage 2, operators (host scipy sparse, float64): discrete exterior calculus
(:mod:`~jghks.operators.dec`: d0, d1, the Hodge stars) and the Laplacians as weak-form
(stiffness, mass) pencils (:mod:`~jghks.operators.laplacians`).
"""

from .dec import (
    cotan_laplacian as cotan_laplacian,
    d0 as d0,
    d1 as d1,
    dual_areas as dual_areas,
    hodge0 as hodge0,
    hodge1 as hodge1,
    hodge2 as hodge2,
)
from .laplacians import (
    HodgeFallbackWarning as HodgeFallbackWarning,
    free_dofs as free_dofs,
    laplacian0 as laplacian0,
    laplacian1 as laplacian1,
    laplacian2 as laplacian2,
    resolve_hodge0 as resolve_hodge0,
)
