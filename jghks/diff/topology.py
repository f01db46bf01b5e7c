"""The static part of a differentiable mesh: connectivity, boundary, kept degrees of freedom and
the fixed sparsity patterns of the Laplacians, built once on the host from ``faces``.

Everything that depends on the vertex positions is a JAX function of ``verts``
(:mod:`jghks.diff.geometry`, :mod:`jghks.diff.assembly`); everything here depends on ``faces``
only. A :class:`Topology` is hashable by identity and registered as a JAX pytree without
leaves, so it can be closed over, passed through ``jax.jit`` / ``jax.vmap`` as static data, or
given as a ``static_argnames`` argument.

Assembly is written as *scatters*: a matrix entry is a sum of contributions
``coef * source[src]`` of one source vector (edge weights, dual areas, per-face local blocks),
``target`` being the index of the entry in the canonical CSR pattern (rows sorted, columns sorted
within a row). The pattern is structural (every entry that the assembly can touch), so it is the
same for every pose; scipy's assembly may drop entries that happen to cancel to zero, which does
not change the matrix.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from ..mesh import topology as _topology

BCS0 = ("neumann", "dirichlet")
BCS1 = ("absolute", "relative")


@dataclasses.dataclass(frozen=True, eq=False)
class Pattern:
    """A canonical CSR sparsity pattern of shape (n, n): ``indptr`` (n + 1,), ``indices`` (nnz,),
    and ``rows`` (nnz,) the row of every stored entry."""

    n: int
    indptr: np.ndarray
    indices: np.ndarray
    rows: np.ndarray

    @property
    def nnz(self) -> int:
        return len(self.indices)

    def csr(self, values):
        """The scipy CSR matrix with these (nnz,) values (host side)."""
        import scipy.sparse as sp

        return sp.csr_matrix((np.asarray(values, np.float64), self.indices, self.indptr),
                             shape=(self.n, self.n))


@dataclasses.dataclass(frozen=True, eq=False)
class Scatter:
    """``values = segment_sum(coef * source[src], target, nnz)`` on ``pattern``."""

    src: np.ndarray
    coef: np.ndarray
    target: np.ndarray
    pattern: Pattern


def pattern_and_targets(rows: np.ndarray, cols: np.ndarray, n: int) -> tuple[Pattern, np.ndarray]:
    """The canonical pattern holding the (row, col) pairs and each pair's entry index."""
    key = rows.astype(np.int64) * n + cols.astype(np.int64)
    uniq, target = np.unique(key, return_inverse=True)
    r, c = np.divmod(uniq, n)
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(r, minlength=n), out=indptr[1:])
    return Pattern(n, indptr, c.astype(np.int32), r.astype(np.int32)), target.reshape(-1)


def _renumber(keep: np.ndarray, n: int) -> np.ndarray:
    """(n,) new index of each kept dof, -1 for the removed ones."""
    new = -np.ones(n, np.int64)
    new[keep] = np.arange(len(keep))
    return new


def _face_pairs(fe: np.ndarray, fs: np.ndarray):
    """Per face the 9 ordered pairs of its local edges: rows, cols and sign products, and the
    index a * 3 + b of the local block entry (face-major, 9 per face)."""
    f = len(fe)
    a = np.repeat(np.arange(3), 3)
    b = np.tile(np.arange(3), 3)
    rows, cols = fe[:, a], fe[:, b]
    signs = fs[:, a] * fs[:, b]
    src = np.arange(f)[:, None] * 9 + (a * 3 + b)[None]
    return rows.ravel(), cols.ravel(), signs.ravel().astype(np.float64), src.ravel()


class Topology:
    """Connectivity of a triangle mesh, for the JAX assembly (see the module docstring).

    Attributes:
        faces (f, 3), edges (e, 2) lower -> higher vertex, face_edges (f, 3), face_signs (f, 3)
        (+1 where edge j agrees with corner j -> j+1), is_boundary_edge (e,),
        is_boundary_vertex (v,), n_verts, n_edges, n_faces. The patterns and scatters of each
        operator are built on first use and kept (:meth:`delta0`, :meth:`delta1`).
    """

    def __init__(self, faces, n_verts: int | None = None):
        faces = np.ascontiguousarray(np.asarray(faces, dtype=np.int64).reshape(-1, 3))
        inc = _topology.incidence(faces)
        self.faces = faces
        self.n_verts = int(faces.max()) + 1 if n_verts is None else int(n_verts)
        self.edges = inc.edges
        self.face_edges = inc.face_edges
        self.face_signs = inc.face_signs.astype(np.float64)
        self.n_edges, self.n_faces = len(inc.edges), len(faces)
        self.is_boundary_edge = inc.face_count == 1
        self.is_boundary_vertex = np.zeros(self.n_verts, bool)
        self.is_boundary_vertex[inc.edges[self.is_boundary_edge].ravel()] = True
        for a in (self.faces, self.edges, self.face_edges, self.face_signs,
                  self.is_boundary_edge, self.is_boundary_vertex):
            a.flags.writeable = False
        self._cache: dict = {}

    # identity semantics: a static argument of jit, a key of caches
    __hash__ = object.__hash__

    def __eq__(self, other):
        return self is other

    def __repr__(self) -> str:
        return f"Topology(v={self.n_verts}, e={self.n_edges}, f={self.n_faces})"

    @classmethod
    def of(cls, faces, n_verts: int | None = None) -> Topology:
        """The topology of ``faces`` (a Topology is returned as is), cached by content so that
        repeated calls with the same faces array share one (and its patterns)."""
        if isinstance(faces, Topology):
            if n_verts is not None and n_verts != faces.n_verts:
                raise ValueError(f"verts has {n_verts} rows, the topology {faces.n_verts}")
            return faces
        faces = np.asarray(faces)
        if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
            raise ValueError(f"faces must be an (f, 3) integer array, got {faces.shape} "
                             f"{faces.dtype} (it is static: a NumPy array, not a traced one)")
        return _cached(faces.astype(np.int64).tobytes(), len(faces),
                       -1 if n_verts is None else int(n_verts))

    # ------------------------------------------------------------------ kept dofs
    def free(self, degree: int, bc: str) -> np.ndarray:
        """Kept indices, as :func:`jghks.operators.free_dofs`."""
        if degree == 0:
            if bc == "neumann":
                return np.arange(self.n_verts)
            if bc == "dirichlet":
                return np.flatnonzero(~self.is_boundary_vertex)
            raise ValueError(f"Delta0: bc must be one of {BCS0}, got {bc!r}")
        if degree == 1:
            if bc == "absolute":
                return np.arange(self.n_edges)
            if bc == "relative":
                return np.flatnonzero(~self.is_boundary_edge)
            raise ValueError(f"Delta1: bc must be one of {BCS1}, got {bc!r}")
        raise ValueError(f"degree must be 0 or 1, got {degree!r}")

    def _keep(self, degree, bc):
        keep = self.free(degree, bc)
        if len(keep) == 0:
            raise ValueError(f"bc={bc!r} leaves no degrees of freedom")
        return keep

    # ------------------------------------------------------------------ Delta0
    def delta0(self, bc: str = "neumann", hodge0: str = "mixed") -> tuple[Scatter, Scatter]:
        """(stiffness, mass) scatters of Delta0: the stiffness from the (e,) cotan weights, the
        mass from the (v,) dual areas (diagonal kinds) or the (f,) areas (``"whitney"``)."""
        key = ("delta0", bc, hodge0 == "whitney")
        if key not in self._cache:
            self._cache[key] = self._delta0(bc, hodge0 == "whitney")
        return self._cache[key]

    def _delta0(self, bc, whitney_mass):
        keep = self._keep(0, bc)
        new = _renumber(keep, self.n_verts)
        n = len(keep)
        a, b = self.edges[:, 0], self.edges[:, 1]
        e = np.arange(self.n_edges)
        rows = np.concatenate([a, b, a, b])
        cols = np.concatenate([a, b, b, a])
        src = np.concatenate([e, e, e, e])
        coef = np.repeat([1.0, 1.0, -1.0, -1.0], self.n_edges)
        K = self._scatter(new[rows], new[cols], src, coef, n)
        if whitney_mass:
            f = self.faces
            i = np.repeat(np.arange(3), 3)
            j = np.tile(np.arange(3), 3)
            mcoef = np.where(i == j, 2.0, 1.0) / 12.0
            M = self._scatter(new[f[:, i].ravel()], new[f[:, j].ravel()],
                              np.repeat(np.arange(self.n_faces), 9), np.tile(mcoef, self.n_faces),
                              n, pattern=K.pattern)
        else:
            M = self._scatter(np.arange(n), np.arange(n), keep, np.ones(n), n)
        return K, M

    def _scatter(self, rows, cols, src, coef, n, pattern: Pattern | None = None) -> Scatter:
        ok = (rows >= 0) & (cols >= 0)
        rows, cols, src, coef = rows[ok], cols[ok], src[ok], coef[ok]
        if pattern is None:
            pattern, target = pattern_and_targets(rows, cols, n)
        else:
            target = entry_index(pattern, rows, cols)
        return Scatter(src.astype(np.int32), coef, target.astype(np.int32), pattern)

    # ------------------------------------------------------------------ Delta1
    def delta1(self, bc: str = "absolute", hodge1_stiffness: str = "whitney") -> dict:
        """What Delta1's assembly needs for ``bc`` (see :func:`jghks.diff.assembly.laplacian1`):

        - ``"curl"``: scatter of d1^T hodge2 d1 from the (f,) inverse areas;
        - ``"sd0"``: scatter of S d0 (kept edges x kept vertices, pattern of shape
          max(e, v)) from S's source (the (9 f,) Whitney local blocks, or the (e,) DEC weights);
        - ``"pairs"``: (p, q, v, target): the co-exact part sum_v SD0[p] w_v SD0[q] per entry;
        - ``"mass"``: scatter of the Whitney 1-form mass from the (9 f,) local blocks;
        - ``"pattern"``: the stiffness pattern (curl and co-exact parts together);
        - ``"keep_edges"``, ``"keep_verts"``.
        """
        key = ("delta1", bc, hodge1_stiffness)
        if key not in self._cache:
            self._cache[key] = self._delta1(bc, hodge1_stiffness)
        return self._cache[key]

    def _delta1(self, bc, stiffness):
        if stiffness not in ("whitney", "dec"):
            raise ValueError(f"hodge1_stiffness must be 'whitney' or 'dec', got {stiffness!r}")
        ke = self._keep(1, bc)
        kv = self.free(0, "neumann" if bc == "absolute" else "dirichlet")
        ne, nv = len(ke), len(kv)
        new_e, new_v = _renumber(ke, self.n_edges), _renumber(kv, self.n_verts)
        fr, fc, fsg, fsrc = _face_pairs(self.face_edges, self.face_signs)
        # the curl part d1^T diag(1/A) d1: per face s_a s_b / A at (e_a, e_b)
        r, c = new_e[fr], new_e[fc]
        ok = (r >= 0) & (c >= 0)
        curl_rc = (r[ok], c[ok], np.repeat(np.arange(self.n_faces), 9)[ok], fsg[ok])
        mass = self._scatter(r, c, fsrc, fsg, ne)
        # S's contributions (row edge, col edge, src, coef), restricted to kept edges
        if stiffness == "whitney":
            s_r, s_c, s_src, s_coef = r[ok], c[ok], fsrc[ok], fsg[ok]
        else:
            s_r = s_c = s_src = np.arange(ne)
            s_src = ke
            s_coef = np.ones(ne)
        # S d0: the column edge [a, b] of S spreads to -1 at a, +1 at b (kept vertices only)
        ends = self.edges[ke[s_c]]
        sd_r = np.concatenate([s_r, s_r])
        sd_c = np.concatenate([new_v[ends[:, 0]], new_v[ends[:, 1]]])
        sd_src = np.concatenate([s_src, s_src])
        sd_coef = np.concatenate([-s_coef, s_coef])
        sd0 = self._scatter(sd_r, sd_c, sd_src, sd_coef, max(ne, nv))
        # pairs of S d0 entries in the same (vertex) column
        P = sd0.pattern
        col = P.indices.astype(np.int64)
        order = np.argsort(col, kind="stable")
        counts = np.bincount(col, minlength=nv)
        starts = np.cumsum(counts) - counts
        reps = counts[col[order]]
        p = np.repeat(order, reps)
        first = np.repeat(starts[col[order]], reps)
        offs = np.arange(len(p)) - np.repeat(np.cumsum(reps) - reps, reps)
        q = order[first + offs]
        pr, qr, pv = P.rows[p], P.rows[q], col[p]
        rows = np.concatenate([curl_rc[0], pr])
        cols = np.concatenate([curl_rc[1], qr])
        pattern, target = pattern_and_targets(rows, cols, ne)
        m = len(curl_rc[0])
        curl = Scatter(curl_rc[2].astype(np.int32), curl_rc[3], target[:m].astype(np.int32),
                       pattern)
        pairs = (p.astype(np.int32), q.astype(np.int32), kv[pv].astype(np.int32),
                 target[m:].astype(np.int32))
        return dict(curl=curl, sd0=sd0, pairs=pairs, mass=mass, pattern=pattern,
                    keep_edges=ke, keep_verts=kv)


def entry_index(pattern: Pattern, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Index in ``pattern`` of each (row, col), which must be stored there."""
    key = pattern.rows.astype(np.int64) * pattern.n + pattern.indices
    want = rows.astype(np.int64) * pattern.n + cols
    idx = np.searchsorted(key, want)
    if np.any(idx >= len(key)) or np.any(key[np.minimum(idx, len(key) - 1)] != want):
        raise ValueError("entry_index: an entry is not in the pattern")
    return idx


@functools.lru_cache(maxsize=32)
def _cached(faces_bytes: bytes, n_faces: int, n_verts: int) -> Topology:
    faces = np.frombuffer(faces_bytes, dtype=np.int64).reshape(n_faces, 3)
    return Topology(faces, None if n_verts < 0 else n_verts)
