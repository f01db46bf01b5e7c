"""Stage 4, kernels (pure JAX; jit / vmap / grad friendly): face frames
(:mod:`~jghks.kernels.frames`), Whitney vectors, GHKS, HKS and their invariants
(:mod:`~jghks.kernels.signatures`), per-vertex descriptors for matching
(:mod:`~jghks.kernels.descriptors`), padding to size buckets and the per-mesh signature
program (:mod:`~jghks.kernels.padded`) and the multi-device versions
(:mod:`~jghks.kernels.sharding`). Nothing here imports scipy or the host stages.
"""

from .frames import FaceGeometry as FaceGeometry, face_frames as face_frames
from .frames import face_geometry as face_geometry
from .padded import Buckets as Buckets, Signatures as Signatures
from .padded import pad_geometry as pad_geometry, pad_spectrum as pad_spectrum
from .padded import all_signatures as all_signatures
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
    whitney_barycenter as whitney_barycenter,
    whitney_by_face as whitney_by_face,
    whitney_vectors as whitney_vectors,
)
