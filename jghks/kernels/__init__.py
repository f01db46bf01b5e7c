"""Stage 4, kernels (pure JAX; jit / vmap / grad friendly), arrays in and arrays out: the face
geometry pytree (:mod:`~jghks.kernels.frames`), Whitney vectors, GHKS, HKS and their invariants
(:mod:`~jghks.kernels.signatures`), per-vertex descriptors for matching
(:mod:`~jghks.kernels.descriptors`), the per-mesh signature program on padded inputs
(:mod:`~jghks.kernels.program`), the multi-device versions (:mod:`~jghks.kernels.sharding`) and
wave kernels (:mod:`~jghks.kernels.wave`). Nothing here reads a mesh, imports scipy or a host
stage: what turns a mesh and its spectra into these arrays is :mod:`jghks.bridge`.
"""

from .frames import FaceGeometry as FaceGeometry
from .program import all_signatures as all_signatures
from .result import Signatures as Signatures
from .signatures import (
    GHKS_INVARIANTS as GHKS_INVARIANTS,
    Invariants as Invariants,
    face_to_vertex as face_to_vertex,
    ghks as ghks,
    ghks_invariants as ghks_invariants,
    ghks_invariants_by_face as ghks_invariants_by_face,
    heat_trace as heat_trace,
    heat_weights as heat_weights,
    hks as hks,
    hks_scaled as hks_scaled,
    integrated_trace as integrated_trace,
    invariants as invariants,
    normalize_by_trace as normalize_by_trace,
    time_scales as time_scales,
    to_ambient as to_ambient,
    whitney_by_face as whitney_by_face,
    whitney_vectors as whitney_vectors,
)
