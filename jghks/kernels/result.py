"""One mesh's signatures as one pytree: :class:`Signatures` holds the **primary** arrays (the
scaled HKS, the two normalized GHKS eigenvalues, the two traces they were divided by, the face
geometry of the averages, the spectra and the mesh), and every other signature follows from
them by the kernels of :mod:`jghks.kernels.signatures`, as a property:

- ``hks = hks_scaled * hks_trace`` (``hks_trace`` = :func:`jghks.heat_trace` of Delta0);
- with ``I = ghks_integrated_trace``, the normalized invariants are ``smaller``, ``larger``,
  ``trace = smaller + larger`` and ``det = smaller * larger * I``; the raw ones are the
  normalized ones times ``I``;
- ``ghks_vertex``: the normalized invariants averaged to the vertices
  (:func:`jghks.face_to_vertex`, area-weighted).

A ``.npz`` result file is a serialization of it under the names of
:data:`jghks.options.OUTPUT_KEYS` (:mod:`jghks.files.contents`): ``signatures[key]`` is the
array of a file key, primary or derived, and :meth:`Signatures.from_arrays` reads the primary
ones back.

The properties are pure JAX under ``jit``, ``vmap`` and ``grad``; on concrete arrays they are
computed in the arrays' own float type (float64 ones under a local x64 context, so that no
value is silently cut to float32), and a host result (NumPy arrays, what
:func:`jghks.compute_signatures` returns) gets NumPy arrays back.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator, Mapping

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .._jax import x64
from ..options import GHKS_INVARIANTS, PRIMARY_KEYS, RESULT_KEYS
from . import signatures as sig

#: Every file key a result can give, and those that are fields (the rest are derived).
KEYS, PRIMARY_FIELDS = RESULT_KEYS, PRIMARY_KEYS
#: The fields whose first axis is the time scales.
TIME_FIELDS = ("ts", "hks_ts", "hks_scaled", "hks_trace", "ghks_smaller_normalized",
               "ghks_larger_normalized", "ghks_integrated_trace")


@dataclasses.dataclass(frozen=True, eq=False)
class Signatures(Mapping):
    """Every signature of one mesh, as a pytree of its primary arrays (t time scales, v
    vertices, f faces, k eigenpairs; padded sizes for a padded program, real ones after
    :func:`jghks.kernels.program.unpad`). Fields that a computation did not make are None (an
    HKS-only result has no GHKS; a kernel result has no mesh or metadata).

    Derived signatures are properties computed from the fields by the kernels (see the
    module's docstring); ``signatures[key]`` gives any file key (``"hks"``,
    ``"ghks_det_vertex"``, ``"metadata"``, ...), and the mapping's keys are those this result
    can give."""

    ts: Float[Array, " t"] | None = None  # time scales of the GHKS
    hks_ts: Float[Array, " t"] | None = None  # time scales of the HKS
    hks_scaled: Float[Array, "t v"] | None = None  # HKS / heat trace
    hks_trace: Float[Array, " t"] | None = None  # the heat trace sum_i exp(-lam_i t), Delta0
    ghks_smaller_normalized: Float[Array, "t f"] | None = None  # eigenvalues of K1 / I(t)
    ghks_larger_normalized: Float[Array, "t f"] | None = None
    ghks_integrated_trace: Float[Array, " t"] | None = None  # I(t) = int tr K1(t)
    faces: Int[Array, "f 3"] | None = None
    areas: Float[Array, " f"] | None = None
    evals0: Float[Array, " k0"] | None = None
    evals1: Float[Array, " k1"] | None = None
    verts: Float[Array, "v 3"] | None = None
    vertex_map: Int[Array, " v"] | None = None
    face_map: Int[Array, " f"] | None = None
    #: JSON text (parameters, library versions, mesh SHA-256, timings): static data of the
    #: pytree, None for a kernel result (``replace(metadata=None)`` before handing a computed
    #: result to ``jax.jit``, which compiles once per distinct static value).
    metadata: str | None = None

    replace = dataclasses.replace
    # identity, not the mapping's element-wise comparison of every (derived) array
    __eq__ = object.__eq__
    __hash__ = object.__hash__

    # ------------------------------------------------------------------ derived signatures
    @property
    def hks(self) -> Float[Array, "t v"]:
        """(t, v) the heat kernel signature: ``hks_scaled * hks_trace``."""
        return self._derive(_hks, "hks_scaled", "hks_trace")

    @property
    def ghks_normalized(self) -> sig.Invariants:
        """The invariants of K1 divided by ``I(t)``, (t, f) each."""
        return self._derive(_normalized, "ghks_smaller_normalized", "ghks_larger_normalized",
                            "ghks_integrated_trace")

    @property
    def ghks(self) -> sig.Invariants:
        """The invariants of K1 at each face barycenter, (t, f) each."""
        return self._derive(_raw, "ghks_smaller_normalized", "ghks_larger_normalized",
                            "ghks_integrated_trace")

    @property
    def ghks_vertex(self) -> sig.Invariants:
        """The normalized invariants averaged to the vertices, (t, v) each."""
        return self._derive(_vertex, "ghks_smaller_normalized", "ghks_larger_normalized",
                            "ghks_integrated_trace", "faces", "areas", n_verts=self.n_verts)

    @property
    def n_verts(self) -> int | None:
        """The number of vertices (of the mesh, or the HKS's columns), None if neither is
        held."""
        for value, axis in ((self.verts, 0), (self.hks_scaled, -1)):
            if value is not None:
                return int(np.shape(value)[axis])
        return None

    def _derive(self, fn, *names, **static):
        missing = [n for n in names if getattr(self, n) is None]
        if missing:
            raise ValueError(f"this result has no {missing}: it was computed without them "
                             "(--hks-only) or read from a file written with --keys; recompute "
                             "with the signatures wanted")
        args = [getattr(self, n) for n in names]
        if any(isinstance(a, jax.core.Tracer) for a in args):
            return fn(*args, **static)  # under jit / vmap / grad: pure JAX
        # concrete arrays: computed in their own float type, float64 under a local x64
        # context (outside one, JAX would cut float64 arrays to float32)
        host = all(isinstance(a, np.ndarray) for a in args)
        floats = [a.dtype for a in args if a.dtype.kind == "f"]
        like = np.result_type(*floats) if floats else np.float64
        args = [a.astype(like) if a.dtype.kind == "f" and a.dtype != like else a
                for a in args]
        with x64(like == np.float64):
            out = fn(*args, **static)
            return jax.tree.map(lambda x: np.asarray(x, like), out) if host else out


    # ------------------------------------------------------------------ file keys
    def __getitem__(self, key: str):
        if key == "metadata":
            if self.metadata is None:
                raise KeyError(key)
            return np.array(self.metadata)
        if key in PRIMARY_FIELDS:
            value = getattr(self, key)
            if value is None:
                raise KeyError(key)
            return value
        parts = key.split("_")
        try:
            if key == "hks":
                return self.hks
            if parts[0] == "ghks" and len(parts) in (2, 3) and parts[1] in GHKS_INVARIANTS:
                kind = parts[2] if len(parts) == 3 else "raw"
                group = {"raw": "ghks", "normalized": "ghks_normalized",
                         "vertex": "ghks_vertex"}.get(kind)
                if group is not None:
                    return getattr(getattr(self, group), parts[1])
        except ValueError as exc:
            raise KeyError(key) from exc
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return iter(self.available())

    def __len__(self) -> int:
        return len(self.available())

    def __contains__(self, key) -> bool:
        return key in self.available()

    def available(self) -> tuple[str, ...]:
        """The file keys this result can give (primary fields held, and what follows from
        them)."""
        held = {f for f in PRIMARY_FIELDS if getattr(self, f) is not None}
        if self.metadata is not None:
            held.add("metadata")
        ghks = {"ghks_smaller_normalized", "ghks_larger_normalized",
                "ghks_integrated_trace"} <= held
        out = []
        for key in KEYS:
            if key in held:
                out.append(key)
            elif key == "hks":
                if self.hks_scaled is not None and self.hks_trace is not None:
                    out.append(key)
            elif key.startswith("ghks_") and ghks and key not in PRIMARY_FIELDS:
                if not key.endswith("_vertex") or {"faces", "areas"} <= held:
                    out.append(key)
        return tuple(out)

    @property
    def info(self) -> dict:
        """The metadata parsed ({} when there is none)."""
        return {} if self.metadata is None else json.loads(self.metadata)

    @classmethod
    def from_arrays(cls, arrays: Mapping) -> Signatures:
        """The result whose file keys are ``arrays`` (a loaded ``.npz``, a dict): the primary
        keys it holds become fields, the heat trace of the HKS is computed from ``evals0`` and
        ``hks_ts`` (:func:`jghks.heat_trace`, in float64). Derived keys in ``arrays`` are not
        read (they follow from the primary ones)."""
        fields = {k: np.asarray(arrays[k]) for k in PRIMARY_FIELDS if k in arrays}
        if "hks_scaled" in fields and "evals0" in fields and "hks_ts" in fields:
            with x64():
                trace = sig.heat_trace(np.asarray(fields["evals0"], np.float64),
                                       np.asarray(fields["hks_ts"], np.float64))
                fields["hks_trace"] = np.asarray(trace)
        meta = arrays.get("metadata") if hasattr(arrays, "get") else None
        if meta is not None and not isinstance(meta, str):
            meta = json.dumps(meta, default=str) if isinstance(meta, dict) else str(np.asarray(meta))
        return cls(**fields, metadata=meta)


_DATA = tuple(f.name for f in dataclasses.fields(Signatures) if f.name != "metadata")
jax.tree_util.register_dataclass(Signatures, data_fields=list(_DATA), meta_fields=["metadata"])


def _hks(scaled, trace):
    return scaled * trace.astype(scaled.dtype)[:, None]


def _normalized(s, big, total):
    total = total.astype(s.dtype)[:, None]
    return sig.Invariants(smaller=s, larger=big, trace=s + big, det=s * big * total)


def _raw(s, big, total):
    i = total.astype(s.dtype)[:, None]
    return sig.Invariants(*(x * i for x in _normalized(s, big, total)))


def _vertex(s, big, total, faces, areas, *, n_verts):
    norm = _normalized(s, big, total)
    per_vertex = sig.face_to_vertex(jnp.stack(norm), faces, areas, n_verts)
    return sig.Invariants(*per_vertex)
