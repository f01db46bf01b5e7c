"""Padding to size buckets: one compiled program for many meshes.

JAX compiles a program for every distinct set of input shapes. Meshes of a data set all differ
in size, so without padding every mesh pays a compile (1-4 s here, more than the eigensolve of
a small mesh). Padding each size up to the next value of a geometric sequence
(:class:`Buckets`) leaves a handful of distinct shapes for a whole data set, at a bounded cost
in wasted work (at most ``ratio - 1`` of each array).

Padding is exact: padded eigenpairs have weight 0 (:attr:`jghks.Spectrum.mask`), padded faces
zero gradients, signs and area, padded vertices and edges zero rows. Every padded entry then
contributes exactly zero to every sum, and :func:`jghks.kernels.program.unpad` cuts the results
back; the real entries equal the unpadded computation to round-off.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..kernels.frames import FaceGeometry
from .geometry import host_dtype


@dataclasses.dataclass(frozen=True)
class Buckets:
    """Sizes padded up to the sequence ``minimum * ratio**i``, each rounded up to a multiple of
    ``multiple`` (so that the sizes are the same on every machine and run, and divide evenly
    over devices and blocks).

    Attributes:
        ratio: growth between buckets (> 1): the padded size is below ``ratio`` times the real
            one (for sizes above ``minimum``), so at most ``ratio - 1`` of the work is padding.
        minimum: the smallest bucket.
        multiple: every bucket is a multiple of this.
        fine_above: from this size on the sequence grows by ``fine_ratio`` instead: a large
            mesh's signature stage costs far more than one compile (on a 1M-vertex mesh, 20-40
            s against 1-3 s), and padding by up to ``ratio`` would add that much of its time
            and of its largest arrays (35 % of a 1M-vertex mesh's with ratio 1.5).
        fine_ratio: the growth between buckets from ``fine_above`` on (> 1, at most ``ratio``).
    """

    ratio: float = 1.5
    minimum: int = 512
    multiple: int = 128
    fine_above: int = 1 << 18
    fine_ratio: float = 1.05

    def __post_init__(self):
        for name in ("ratio", "fine_ratio"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 1.0 and math.isfinite(value)):
                raise ValueError(f"Buckets.{name} must be a finite number > 1, got {value!r}")
        if self.fine_ratio > self.ratio:
            raise ValueError(f"Buckets.fine_ratio ({self.fine_ratio!r}) must not exceed "
                             f"Buckets.ratio ({self.ratio!r})")
        for name in ("minimum", "multiple", "fine_above"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"Buckets.{name} must be an integer >= 1, got {value!r}")

    def size(self, n: int) -> int:
        """The bucket of a size n >= 0: the smallest sequence value >= n."""
        return self._sizes(lambda s: s >= n)

    def shape(self, n_verts: int, n_edges: int, n_faces: int,
              n_extra: int = 0) -> tuple[int, int, int]:
        """Padded (vertices, edges, faces) of a mesh, all three from one bucket S of faces:
        (S / 2, 3 S / 2, S) plus one ``multiple`` of slack, the proportions of a closed
        surface, so that a data set's meshes fall into one program per face bucket; a mesh
        with relatively more vertices or edges (boundaries, many components), or more extra
        vertex slots ``n_extra`` (:func:`jghks.bridge.geometry.vertex_slots`: vertices of
        degree above 8) than :meth:`extra` holds, moves up to the bucket that holds them all."""
        def fits(s):
            v, e = self._round(s // 2) + self.multiple, self._round(3 * s // 2) + self.multiple
            return n_verts <= v and n_edges <= e and n_faces <= s and n_extra <= self.extra(s)

        s = self._sizes(fits)
        return self._round(s // 2) + self.multiple, self._round(3 * s // 2) + self.multiple, s

    def extra(self, n_faces: int) -> int:
        """Extra vertex slots of the bucket of ``n_faces`` (padded) faces: one per 8 faces, room
        for a quarter of a closed mesh's vertices at degree 9-16."""
        return self._round(n_faces // 8)

    def _round(self, n: int) -> int:
        return -(-n // self.multiple) * self.multiple

    def _sizes(self, accept) -> int:
        size, fine = self._round(self.minimum), self._round(self.fine_above)
        while not accept(size):
            if size < fine:  # the coarse sequence, with a stop at fine_above itself
                size = min(self._round(math.ceil(size * self.ratio)), fine)
            else:
                size = self._round(math.ceil(size * self.fine_ratio))
        return size


def pad_spectrum(spec, rows: int, k: int | None = None, dtype=None):
    """A :class:`jghks.Spectrum` with ``rows`` rows and ``k`` pairs (default: its own k), JAX
    leaves of ``dtype`` (default: JAX's default float type).

    Padded rows are zero; padded pairs have zero eigenvectors, the largest real eigenvalue (so
    the time-scale rule and the exponentials are unchanged) and mask 0."""
    evals, evecs = np.asarray(spec.evals), np.asarray(spec.evecs)
    n, k_real = evecs.shape
    k = k_real if k is None else int(k)
    if rows < n or k < k_real:
        raise ValueError(f"cannot pad a spectrum of {n} rows and {k_real} pairs to {rows} rows "
                         f"and {k} pairs (padding only adds)")
    dt = host_dtype(dtype)  # padded and converted on the host: no per-shape device program
    mask = np.zeros(k, dt)
    mask[:k_real] = 1.0 if spec.mask is None else np.asarray(spec.mask)
    ev = np.full(k, evals.max() if k_real else 0.0, dt)
    ev[:k_real] = evals
    X = np.zeros((rows, k), dt)
    X[:n, :k_real] = evecs
    return type(spec)(*jax.device_put((ev, X)), spec.degree, spec.info, jax.device_put(mask))


def pad_geometry(geometry: FaceGeometry, n_faces: int, n_verts: int,
                 n_extra: int | None = None) -> FaceGeometry:
    """``geometry`` with ``n_faces`` faces, ``n_verts`` vertices and ``n_extra`` extra vertex
    slots (default: its own): the padded faces have zero frames, gradients, signs and area
    (they point at vertex and edge 0, with weight 0), the padded slots weight 0."""
    f, v = geometry.n_faces, geometry.n_verts
    nx = geometry.slot_owner.shape[0]
    n_extra = nx if n_extra is None else n_extra
    if n_faces < f or n_verts < v or n_extra < nx:
        raise ValueError(f"cannot pad a geometry of {f} faces, {v} vertices and {nx} extra "
                         f"vertex slots to {n_faces}, {n_verts} and {n_extra}")

    def pad(x, n):
        return jnp.pad(x, [(0, n - x.shape[0])] + [(0, 0)] * (x.ndim - 1))

    def slots(a):  # (width, v + x) columns: the vertex columns padded to n_verts, the extra
        # columns to n_extra
        return jnp.concatenate([jnp.pad(a[:, :v], [(0, 0), (0, n_verts - v)]),
                                jnp.pad(a[:, v:], [(0, 0), (0, n_extra - nx)])], axis=1)

    return FaceGeometry(
        frames=pad(geometry.frames, n_faces), grads=pad(geometry.grads, n_faces),
        face_edges=pad(geometry.face_edges, n_faces), face_signs=pad(geometry.face_signs, n_faces),
        areas=pad(geometry.areas, n_faces), faces=pad(geometry.faces, n_faces),
        vertex_areas=pad(geometry.vertex_areas, n_verts),
        slot_faces=slots(geometry.slot_faces), slot_weights=slots(geometry.slot_weights),
        slot_owner=pad(geometry.slot_owner, n_extra),
    )
