"""Functional maps (Ovsjanikov et al. 2012) with ZoomOut refinement (Melzi et al. 2019), pure JAX.

Conventions (those of pyFM). Shape 1 is the source, 2 the target; Phi_s (n_s, k_s) are the
Delta0 eigenvectors, orthonormal for the diagonal vertex mass m_s (Phi^T diag(m) Phi = I). The
functional map C (k2, k1) takes the coefficients a = Phi1^T m1 f of a function f on shape 1 to
those of the corresponding function on shape 2; a point-to-point map T_21 (every vertex of 2 ->
a vertex of 1) gives C = Phi2^T m2 Phi1[T_21] (functions pulled back along T_21), and C gives
T_21 back as: y -> the x whose carried delta C Phi1[x]^T is nearest to Phi2[y].

:func:`functional_map` minimizes the convex quadratic energy in C

    w_descr ||C A - B||^2                                  descriptor preservation
  + w_lap   sum_ij R_ij C_ij^2                           Laplacian commutativity
  + w_dcomm  sum_d ||C X1_d - X2_d C||^2                   descriptor commutativity
  + w_orient sum_d ||C O1_d - O2_d C||^2                   orientation (Ren et al. 2018)

each weight divided by the value its term takes at a random orthogonal C (so weights of 1
balance the terms whatever the mesh, basis size or number of descriptors), with
A = Phi1^T m1 F1, B = Phi2^T m2 F2 the descriptors' coefficients (each descriptor first
scaled to unit L2 norm on its own shape), mu = lam / max(lam1, lam2) the eigenvalues made
scale-free, X_d = Phi^T m diag(f_d) Phi the multiplication by descriptor d (Nogneng &
Ovsjanikov 2017: a map that preserves f_d commutes with multiplying by it), and O_d the
orientation operator of descriptor d: the coefficients of the function
<n x grad f_d, grad u> (the rotated gradient of the descriptor along the gradient of u), which
changes sign under a mirror, so that the term prefers the orientation-preserving map (left stays
left). Without the last two terms the energy separates by rows of C and each row is one small
linear solve (closed form, vmapped); with them, conjugate gradients on vec(C) from that start.
Both are differentiable (:mod:`jghks.matching.fmaps.fit` differentiates through them).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int


class Energy(NamedTuple):
    """Weights of the functional-map energy (arrays or floats: a pytree, no recompile)."""

    descr: float = 1.0
    lap: float = 1e-2
    dcomm: float = 0.0
    orient: float = 0.0


# ---------------------------------------------------------------------- coefficients
@jax.jit
def normalize(F: Float[Array, "n p"], mass: Float[Array, " n"]) -> Float[Array, "n p"]:
    """Each descriptor (column) divided by its L2 norm on the shape (mass-weighted)."""
    norms = jnp.sqrt(jnp.sum(mass[:, None] * F * F, axis=0, keepdims=True))
    return F / jnp.maximum(norms, jnp.finfo(F.dtype).tiny)


@jax.jit
def coefficients(evecs: Float[Array, "n k"], mass: Float[Array, " n"],
                 F: Float[Array, "n p"]) -> Float[Array, "k p"]:
    """(k, p) Phi^T diag(m) F: the spectral coefficients of p functions."""
    return evecs.T @ (mass[:, None] * F)


@jax.jit
def orientation_operators(evecs: Float[Array, "n k"], F: Float[Array, "n p"],
                          grads: Float[Array, "f 3 2"], faces: Int[Array, "f 3"],
                          areas: Float[Array, " f"]) -> Float[Array, "p k k"]:
    """(p, k, k) O_d = Phi^T M <J grad f_d, grad Phi> for each descriptor d: per face, the
    rotated (by +90 degrees about the normal, J) gradient of f_d dotted with the gradient of
    each basis function, spread to the face's corners with weight area / 3 (the lumped mass).
    ``grads`` are the hat-function gradients in each face's frame (:func:`jghks.face_geometry`)."""
    corner = evecs[faces]  # (f, 3, k)
    grad_phi = jnp.einsum("fja,fjk->fak", grads, corner)  # (f, 2, k)
    grad_f = jnp.einsum("fja,fjp->fap", grads, F[faces])  # (f, 2, p)
    rot = jnp.stack([-grad_f[:, 1], grad_f[:, 0]], axis=1)  # J grad f
    inner = jnp.einsum("fap,fak->pfk", rot, grad_phi)  # (p, f, k)
    spread = (areas / 3.0)[:, None] * corner.sum(axis=1)  # (f, k): sum over corners of Phi
    return jnp.einsum("fj,pfk->pjk", spread, inner)


# ---------------------------------------------------------------------- the map
@jax.jit
def resolvent_mask(evals1: Float[Array, " k1"], evals2: Float[Array, " k2"],
                   gamma: float = 0.5) -> Float[Array, "k2 k1"]:
    """(k2, k1) penalty of C_ij for the Laplacian commutativity term: the squared difference of
    the two eigenvalues' resolvent values, R(mu) = (mu^g, 1) / (mu^2g + 1) with mu = lam / the
    largest eigenvalue of both (Ren et al. 2019). Unlike (lam1_j - lam2_i)^2 it stays bounded,
    so the high frequencies do not swamp the low ones."""
    scale = jnp.maximum(jnp.max(evals1), jnp.max(evals2))

    def resolvent(lam):
        mu = jnp.maximum(lam / scale, 0.0) ** gamma
        return mu / (mu * mu + 1.0), 1.0 / (mu * mu + 1.0)

    (x1, y1), (x2, y2) = resolvent(evals1), resolvent(evals2)
    return (x1[None, :] - x2[:, None]) ** 2 + (y1[None, :] - y2[:, None]) ** 2



@jax.jit
def multiplication_operators(evecs: Float[Array, "n k"], mass: Float[Array, " n"],
                             F: Float[Array, "n p"]) -> Float[Array, "p k k"]:
    """(p, k, k) X_d = Phi^T diag(m f_d) Phi: multiplication by each descriptor, in the basis."""
    return jnp.einsum("nk,np,nj->pkj", evecs, mass[:, None] * F, evecs)


@partial(jax.jit, static_argnames=("maxiter",))
def functional_map(A: Float[Array, "k1 p"], B: Float[Array, "k2 p"], evals1: Float[Array, " k1"],
                   evals2: Float[Array, " k2"], energy: Energy = Energy(),
                   dcomm: tuple | None = None, orient: tuple | None = None, maxiter: int = 500
                   ) -> Float[Array, "k2 k1"]:
    """The functional map C (k2, k1) minimizing the energy of the module docstring; ``dcomm``
    and ``orient`` are the operator pairs (X1 (q, k1, k1), X2 (q, k2, k2)) of
    :func:`multiplication_operators` and (O1, O2) of :func:`orientation_operators`."""
    D2 = resolvent_mask(evals1, evals2)  # (k2, k1)
    k = min(A.shape[0], B.shape[0])
    # each term's weight is relative to the value the term takes at a random orthogonal map
    # (E C_ij^2 = 1/k, cross terms average out), so that the weights compare across meshes,
    # descriptor counts and bases: ||A||^2 + ||B||^2, sum(D2) / k, sum_d ||X1_d||^2 + ||X2_d||^2
    w_d = energy.descr / (jnp.sum(A * A) + jnp.sum(B * B))
    w_l = energy.lap / (jnp.sum(D2) / k)
    AAt = A @ A.T

    def row(b, d2):  # min w_d |A^T c - b|^2 + w_l sum_j d2_j c_j^2, per row of C
        return jnp.linalg.solve(w_d * AAt + jnp.diag(w_l * d2), w_d * (A @ b))

    C0 = jax.vmap(row)(B, D2)
    pairs = [(w / (jnp.sum(ops[0] ** 2) + jnp.sum(ops[1] ** 2)), ops)
             for w, ops in ((energy.dcomm, dcomm), (energy.orient, orient)) if ops is not None]
    if not pairs:
        return C0

    def hessian(C):  # the energy's Hessian applied to C (it is quadratic)
        out = w_d * (C @ AAt) + w_l * D2 * C
        for w, (X1, X2) in pairs:
            comm = jnp.einsum("ij,djk->dik", C, X1) - jnp.einsum("dij,jk->dik", X2, C)
            out = out + w * (jnp.einsum("dik,djk->ij", comm, X1)
                             - jnp.einsum("dji,djk->ik", X2, comm))
        return out

    rhs = w_d * (B @ A.T)
    C, _ = jax.scipy.sparse.linalg.cg(hessian, rhs, x0=C0, maxiter=maxiter, tol=1e-10)
    return C


# ---------------------------------------------------------------------- point to point
@partial(jax.jit, static_argnames=("chunk",))
def pointwise_map(C: Float[Array, "k2 k1"], evecs1: Float[Array, "n1 k1"],
                  evecs2: Float[Array, "n2 k2"], chunk: int = 4096) -> Int[Array, " n2"]:
    """(n2,) for each vertex y of shape 2, the vertex x of shape 1 whose image C Phi1[x]^T (the
    coefficients of a delta at x, carried to shape 2) is nearest to Phi2[y]. (Comparing Phi2 C
    with Phi1 instead is the same only for an orthogonal C: from a 10 x 10 ground-truth block it
    left ZoomOut at 0.069 mean error on a TOSCA cat pair, against 0.026 this way.) Memory:
    ``chunk`` rows of distances at a time (chunk x n1)."""
    emb1 = evecs1 @ C.T  # (n1, k2)
    sq1 = jnp.sum(emb1 * emb1, axis=1)
    n2 = evecs2.shape[0]
    c = min(chunk, n2)
    # blocks of c rows, the last one shifted back to end at n2 (it overlaps the one before):
    # no padded copy (padding the rows and taking the argmin crashed XLA's CPU backend in
    # jax 0.10.2: a segmentation fault, reproduced outside this code)
    starts = jnp.minimum(jnp.arange(-(-n2 // c)) * c, n2 - c)

    def nearest(start):
        q = jax.lax.dynamic_slice_in_dim(evecs2, start, c, axis=0)
        return jnp.argmin(sq1[None, :] - 2.0 * q @ emb1.T, axis=1)

    rows = jax.lax.map(nearest, starts)  # (blocks, c)
    return jnp.zeros(n2, rows.dtype).at[starts[:, None] + jnp.arange(c)].set(rows)


@jax.jit
def map_from_pointwise(p2p_21: Int[Array, " n2"], evecs1: Float[Array, "n1 k1"],
                       evecs2: Float[Array, "n2 k2"], mass2: Float[Array, " n2"]
                       ) -> Float[Array, "k2 k1"]:
    """(k2, k1) C = Phi2^T m2 Phi1[T_21]: the functional map of a point-to-point map."""
    return evecs2.T @ (mass2[:, None] * evecs1[p2p_21])


@partial(jax.jit, static_argnames=("k_final", "step", "chunk"))
def zoomout(C0: Float[Array, "a b"], evecs1: Float[Array, "n1 K1"], evecs2: Float[Array, "n2 K2"],
            mass2: Float[Array, " n2"], k_final: int, step: int = 5, chunk: int = 4096
            ) -> tuple[Float[Array, "k k"], Int[Array, " n2"]]:
    """ZoomOut: from C0 (k0, k0), alternate point-to-point map and functional map, growing the
    basis by ``step`` up to ``k_final`` (<= the columns of both bases). One compiled program:
    every iteration works on k_final columns with the inactive ones masked to zero. Returns the
    final (k_final, k_final) map and the point-to-point map T_21 from it."""
    k0 = C0.shape[0]
    Phi1, Phi2 = evecs1[:, :k_final], evecs2[:, :k_final]
    C = jnp.zeros((k_final, k_final), C0.dtype).at[:k0, :k0].set(C0)
    sizes = [k0, *range(k0 + step, k_final + 1, step)]
    if sizes[-1] != k_final:
        sizes.append(k_final)
    cols = jnp.arange(k_final)

    def body(C, k):  # C is zero outside its k_prev x k_prev block
        prev = (cols < k[0]).astype(C.dtype)
        grown = (cols < k[1]).astype(C.dtype)
        p2p = pointwise_map(C, Phi1 * prev, Phi2 * prev, chunk=chunk)
        return map_from_pointwise(p2p, Phi1 * grown, Phi2 * grown, mass2), None

    steps = jnp.asarray([sizes[:-1], sizes[1:]]).T
    C, _ = jax.lax.scan(body, C, steps)
    return C, pointwise_map(C, Phi1, Phi2, chunk=chunk)


# ---------------------------------------------------------------------- on the host
# The same operators and map as the JAX functions above, in NumPy (float64, no compilation):
# what match_meshes runs. The JAX ones stay the differentiable path (fit.py).
_BLAS = []  # threadpoolctl's controller of the BLAS libraries loaded, found once


def _blas():
    """threadpoolctl's controller of the BLAS libraries loaded at its first use (NumPy's, which
    every product and solve here runs on, among them), found once: a limit from it costs
    0.02 ms, ``threadpool_limits`` 1.1 ms (it searches the loaded libraries each time; a match
    enters about 55 limits)."""
    if not _BLAS:
        import threadpoolctl

        _BLAS.append(threadpoolctl.ThreadpoolController().select(user_api="blas"))
    return _BLAS[0]


def _one_blas_thread():
    """BLAS on one thread for the small products (k x n x k, k <= 110, and the (k k)-sized
    solve): handing them to OpenBLAS's threads costs more than they do, and on a loaded machine
    many times more (a 110 x 5000 x 80 product: 0.008 s on one thread, up to 0.16 s on two
    while another job ran). The nearest-neighbour GEMMs (n x k x n) run on one BLAS thread
    each too, their blocks shared among threads of their own (:func:`nearest_rows`)."""
    return _blas().limit(limits=1)


def _blas_threads() -> int:
    """The threads BLAS may use now: the fewest of any BLAS library's that :func:`_blas`
    controls (1 inside a one-thread limit)."""
    return max(1, min((lib.num_threads for lib in _blas().lib_controllers), default=1))


def _multiplication_operators_host(evecs, mass, F, block: int = 128) -> np.ndarray:
    """The body of :func:`multiplication_operators_host`."""
    P, m, F = (np.asarray(x, np.float64) for x in (evecs, mass, F))
    n, k = P.shape
    p = F.shape[1]
    out = np.zeros((k, p * k))
    mF = m[:, None] * F
    for a in range(0, n, block):
        w = (mF[a:a + block, :, None] * P[a:a + block, None, :]).reshape(-1, p * k)
        out += P[a:a + block].T @ w
    return np.ascontiguousarray(out.reshape(k, p, k).transpose(1, 0, 2))


def _orientation_operators_host(evecs, F, grads, faces, areas, block: int = 128) -> np.ndarray:
    """The body of :func:`orientation_operators_host`."""
    P, F, G = (np.asarray(x, np.float64) for x in (evecs, F, grads))
    faces, areas = np.asarray(faces), np.asarray(areas, np.float64)
    k, p = P.shape[1], F.shape[1]
    out = np.zeros((k, p * k))
    for a in range(0, len(faces), block):
        fb, g = faces[a:a + block], G[a:a + block]
        corner = P[fb]  # (b, 3, k)
        grad_phi = np.einsum("fja,fjk->fak", g, corner)  # (b, 2, k)
        grad_f = np.einsum("fja,fjp->fap", g, F[fb])  # (b, 2, p)
        # <J grad f, grad phi> with J grad f = (-grad_f[1], grad_f[0]): per face the rank-2
        # product [grad_f[0], -grad_f[1]] (p, 2) . [grad_phi[1]; grad_phi[0]] (2, k), one
        # stacked matmul (on a 5000-vertex cat with 80 descriptors 0.10 s against 0.15-0.24 s
        # for the two broadcast products and their difference)
        inner = np.matmul(np.stack([grad_f[:, 0], -grad_f[:, 1]], axis=2),
                          grad_phi[:, ::-1])  # (b, p, k)
        spread = (areas[a:a + block] / 3.0)[:, None] * corner.sum(axis=1)  # (b, k)
        out += spread.T @ inner.reshape(len(fb), p * k)
    return np.ascontiguousarray(out.reshape(k, p, k).transpose(1, 0, 2))


def multiplication_operators_host(evecs, mass, F, block: int = 128) -> np.ndarray:
    """:func:`multiplication_operators` in NumPy: (p, k, k) Phi^T diag(m f_d) Phi, as one GEMM
    per block of ``block`` vertices (BLAS on one thread)."""
    with _one_blas_thread():
        return _multiplication_operators_host(evecs, mass, F, block)


def orientation_operators_host(evecs, F, grads, faces, areas, block: int = 128) -> np.ndarray:
    """:func:`orientation_operators` in NumPy: (p, k, k) O_d = Phi^T M <J grad f_d, grad Phi>,
    one GEMM per block of ``block`` faces (BLAS on one thread)."""
    with _one_blas_thread():
        return _orientation_operators_host(evecs, F, grads, faces, areas, block)


def functional_map_host(A, B, evals1, evals2, energy: Energy = Energy(), dcomm=None,
                        orient=None) -> np.ndarray:
    """:func:`functional_map` in NumPy: the same energy and weights, its minimizer by one
    dense solve of the (k2 k1, k2 k1) normal equations (the energy is a convex quadratic in
    vec(C), its Hessian symmetric positive definite) instead of conjugate gradients;
    without ``dcomm`` and ``orient`` the rows' closed form. Equal to :func:`functional_map` up
    to its conjugate-gradient tolerance (relative 4e-9 on a TOSCA cat pair with all four
    terms). BLAS on one thread."""
    with _one_blas_thread():
        return _functional_map_host(A, B, evals1, evals2, energy, dcomm, orient)


def resolvent_mask_host(evals1, evals2, gamma: float = 0.5) -> np.ndarray:
    """:func:`resolvent_mask` in NumPy."""
    e1, e2 = np.asarray(evals1, np.float64), np.asarray(evals2, np.float64)
    scale = max(e1.max(), e2.max())

    def resolvent(lam):
        mu = np.maximum(lam / scale, 0.0) ** gamma
        return mu / (mu * mu + 1.0), 1.0 / (mu * mu + 1.0)

    (x1, y1), (x2, y2) = resolvent(e1), resolvent(e2)
    return (x1[None, :] - x2[:, None]) ** 2 + (y1[None, :] - y2[:, None]) ** 2


def _functional_map_host(A, B, evals1, evals2, energy: Energy = Energy(), dcomm=None,
                        orient=None) -> np.ndarray:
    """The body of :func:`functional_map_host`."""
    A, B = np.asarray(A, np.float64), np.asarray(B, np.float64)
    D2 = resolvent_mask_host(evals1, evals2)  # (k2, k1)
    k2, k1 = D2.shape
    k = min(A.shape[0], B.shape[0])
    w_d = float(energy.descr) / (np.sum(A * A) + np.sum(B * B))
    w_l = float(energy.lap) / (np.sum(D2) / k)
    AAt = A @ A.T
    pairs = [(float(w) / (np.sum(np.asarray(o[0]) ** 2) + np.sum(np.asarray(o[1]) ** 2)), o)
             for w, o in ((energy.dcomm, dcomm), (energy.orient, orient)) if o is not None]
    rhs = w_d * (B @ A.T)  # (k2, k1)
    if not pairs:  # per row i: (w_d A A^T + diag(w_l D2_i)) c_i = w_d A b_i
        mats = w_d * AAt[None] + w_l * D2[:, :, None] * np.eye(k1)[None]
        return np.linalg.solve(mats, rhs[:, :, None])[:, :, 0]
    # the Hessian on vec(C) (row-major): w_d I (x) AA^T + w_l diag(D2), and for each operator
    # pair sum_d L_d^T L_d with L_d C = C X1_d - X2_d C, i.e. I (x) sum X1 X1^T
    # + sum X2^T X2 (x) I - (K + K^T), K = sum_d X2_d (x) X1_d; built in place as H4[i, a, j, b]
    # (the (i, a), (j, b) entry), with one GEMM for K of every pair
    ops = [(w, np.asarray(X1, np.float64), np.asarray(X2, np.float64)) for w, (X1, X2) in pairs]
    left = w_d * AAt  # the (k1, k1) diagonal blocks
    right = np.zeros((k2, k2))  # times the identity on the a, b index
    for w, X1, X2 in ops:
        left += w * np.einsum("dab,dcb->ac", X1, X1)
        right += w * np.einsum("dji,djk->ik", X2, X2)
    X2w = np.concatenate([w * X2.reshape(len(X2), k2 * k2) for w, _, X2 in ops])
    X1s = np.concatenate([X1.reshape(len(X1), k1 * k1) for _, X1, _ in ops])
    K = (X2w.T @ X1s).reshape(k2, k2, k1, k1).transpose(0, 2, 1, 3)  # K4[i, a, j, b]
    H4 = np.empty((k2, k1, k2, k1))
    np.negative(np.add(K, K.transpose(2, 3, 0, 1), out=H4), out=H4)
    i2, i1 = np.arange(k2), np.arange(k1)
    H4[i2, :, i2, :] += left  # (k2, k1, k1): H4[i, a, i, b]
    H4[:, i1, :, i1] += right  # (k1, k2, k2): H4[i, a, j, a]
    H = H4.reshape(k2 * k1, k2 * k1)
    H.flat[::k2 * k1 + 1] += w_l * D2.ravel()
    return np.linalg.solve(H, rhs.ravel()).reshape(k2, k1)


#: The float32 distance block of one nearest-neighbour step, in bytes (:func:`nn_chunk`): small
#: enough that the passes over it after its GEMM stay in cache. On the 16 searches of a
#: cat0-cat1 ZoomOut (2 cores, 5000 targets: 209 queries a block) 0.51-0.61 s, against
#: 0.76-0.80 s for 2048-query blocks on BLAS's two threads, with the machine otherwise idle.
NN_BLOCK_BYTES = 4 << 20


def nn_chunk(n_targets: int) -> int:
    """Queries per block of :func:`nearest_rows`: as many as make a (chunk, n_targets) float32
    block of at most :data:`NN_BLOCK_BYTES` bytes, at least one."""
    return max(1, NN_BLOCK_BYTES // (4 * max(1, int(n_targets))))


def nearest_rows(queries: np.ndarray, targets: np.ndarray, chunk: int | None = None,
                 workers: int | None = None) -> np.ndarray:
    """(nq,) for each row of ``queries``, the row of ``targets`` nearest in Euclidean distance
    (the first of equally near ones, as ``np.argmin``): NumPy, blocks of ``chunk`` queries (None:
    :func:`nn_chunk`, a float32 block of :data:`NN_BLOCK_BYTES`), no compilation.

    Each block is screened by one float32 GEMM of [q, 1] . [-2 t, |t|^2]^T (the squared
    distance less |q|^2, which does not change the argmin); a target stays a candidate when its
    float32 value is within twice the float32 error bound of the block row's least, so the
    float64 nearest is always among the candidates, and the candidates alone are then compared
    in float64 (usually one or two per query). The result is the float64 search's, up to ties
    within float64 round-off, whatever the block size. (A KD-tree, scipy's cKDTree as pyFM uses,
    is several times slower on the 35-110 dimensional embeddings of ZoomOut:
    experiments/bench_match.py.)

    The blocks are shared among ``workers`` threads (None: as many as BLAS may use), each
    GEMM on one BLAS thread: the 16 searches of a cat0-cat1 ZoomOut while another job held one
    of 2 cores took 1.0 s so, against 1.8 s in 2048-query blocks on OpenBLAS's two threads and
    4.8 s in 256-query blocks (its threads wait for each other at every small GEMM)."""
    t = np.asarray(targets, np.float64)
    q = np.asarray(queries, np.float64)
    if t.ndim != 2 or q.ndim != 2 or t.shape[1] != q.shape[1]:
        raise ValueError(f"nearest_rows: queries {q.shape} and targets {t.shape} must be 2-D "
                         "with the same number of columns")
    if len(t) == 0:
        raise ValueError("nearest_rows: no targets")
    k = t.shape[1]
    sq_t = np.einsum("ij,ij->i", t, t)
    t_max = np.sqrt(sq_t.max(initial=0.0))
    aug_t = np.concatenate([-2.0 * t, sq_t[:, None]], axis=1).T.astype(np.float32)
    aug_t = np.ascontiguousarray(aug_t)
    # |float32 value - exact value| <= gamma * (2 |q| |t| + |t|^2): the rounding of the inputs
    # to float32 (3 u) and the float32 dot product of k + 1 terms in any order (gamma_{k+1});
    # (k + 4) u with a margin covers both
    gamma = 1.01 * (k + 4) * float(np.finfo(np.float32).eps / 2)
    norm_q = np.sqrt(np.einsum("ij,ij->i", q, q))
    bound = gamma * (2.0 * norm_q * t_max + t_max * t_max)  # per query
    out = np.empty(len(q), np.int64)
    chunk = nn_chunk(len(t)) if chunk is None else max(1, int(chunk))

    def search(a):  # the queries a:a + chunk; writes their rows of out
        block = q[a:a + chunk]
        aug_q = np.empty((len(block), k + 1), np.float32)
        aug_q[:, :k], aug_q[:, k] = block, 1.0
        d = aug_q @ aug_t  # (c, nt) float32
        rows = np.arange(len(block))
        best = np.argmin(d, axis=1)
        lowest = d[rows, best]
        # candidates: within 2 bounds of the row's least (rounded up to the next float32)
        limit = np.nextafter((lowest + 2.0 * bound[a:a + chunk]).astype(np.float32),
                             np.float32(np.inf))
        d[rows, best] = np.inf
        open_rows = np.flatnonzero(d.min(axis=1) <= limit)  # a second candidate
        out[a:a + len(block)] = best
        if len(open_rows):
            d[rows, best] = lowest
            r, c = np.nonzero(d[open_rows] <= limit[open_rows, None])
            r = open_rows[r]
            exact = sq_t[c] - 2.0 * np.einsum("ij,ij->i", block[r], t[c])
            order = np.lexsort((exact, r))  # by row, then value; stable: ties keep c ascending
            r, c = r[order], c[order]
            first = np.flatnonzero(np.r_[True, r[1:] != r[:-1]])
            out[a + r[first]] = c[first]

    starts = range(0, len(q), chunk)
    if workers is None:
        workers = _blas_threads()
    workers = max(1, min(int(workers), len(starts)))
    with _one_blas_thread():
        if workers == 1:
            for a in starts:
                search(a)
        else:  # NumPy's GEMM and reductions release the GIL: the threads run side by side
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(workers) as pool:
                for _ in pool.map(search, starts):
                    pass
    return out


def pointwise_map_host(C, evecs1, evecs2, rows=None, targets=None) -> np.ndarray:
    """:func:`pointwise_map` on the host (NumPy): for each vertex y of shape 2 (or each of
    ``rows``), the vertex x of shape 1 (or of ``targets``) whose C Phi1[x]^T is nearest to
    Phi2[y]."""
    C, P1, P2 = (np.asarray(x, np.float64) for x in (C, evecs1, evecs2))
    q = P2[:, :C.shape[0]] if rows is None else P2[rows, :C.shape[0]]
    if targets is not None:
        targets = np.asarray(targets)
    with _one_blas_thread():  # the (n1, k) x (k, k) product is small
        emb = (P1[:, :C.shape[1]] if targets is None else P1[targets, :C.shape[1]]) @ C.T
    found = nearest_rows(q, emb)
    return found if targets is None else targets[found]


def zoomout_host(C0, evecs1, evecs2, mass2, k_final: int, step: int = 5, rows=None,
                 targets=None) -> tuple[np.ndarray, np.ndarray]:
    """ZoomOut as :func:`zoomout` (the same sizes k0, k0 + step, ..., k_final), as a loop on the
    host in NumPy: each step works on the basis' first k columns only (no padding, no compile).

    ``rows``: None, every step as :func:`zoomout` (C = Phi2^T m2 Phi1[T_21], the projection
    of Phi1[T_21] on basis 2); or vertex ids of shape 2 (e.g. farthest-point samples): the
    intermediate steps map only those vertices (to any vertex of shape 1) and fit C to them by
    least squares weighted by the vertex mass, ``min sum_r m_r |Phi2[r] C - Phi1[T(r)]|^2``,
    as in ZoomOut's accelerated variant (Melzi et al. 2019, on samples); the final map is of
    every vertex. ``targets``: vertex ids of shape 1 that the intermediate steps map to (None:
    all); the final map is to every vertex. Returns (C (k_final, k_final), T_21)."""
    P1, P2 = np.asarray(evecs1, np.float64), np.asarray(evecs2, np.float64)
    m2 = np.asarray(mass2, np.float64)
    C = np.asarray(C0, np.float64)
    k0 = C.shape[0]
    sizes = [k0, *range(k0 + step, k_final + 1, step)]
    if sizes[-1] != k_final:
        sizes.append(k_final)
    if rows is not None:
        rows = np.asarray(rows)
        w = np.sqrt(m2[rows])[:, None]
    m2P2 = np.ascontiguousarray((m2[:, None] * P2[:, :k_final]).T)  # (k_final, n2)
    for k_prev, k in zip(sizes[:-1], sizes[1:]):
        p2p = pointwise_map_host(C, P1[:, :k_prev], P2[:, :k_prev], rows, targets)
        with _one_blas_thread():
            if rows is None:
                C = m2P2[:k] @ P1[p2p, :k]  # Phi2^T m2 Phi1[T_21]
            else:  # C = argmin |diag(w) (Phi2[rows] C - Phi1[T])|, by the normal equations
                # (the weighted samples are close to orthonormal: a well-conditioned system)
                A = w * P2[rows, :k]
                C = np.linalg.solve(A.T @ A, A.T @ (w * P1[p2p, :k]))
    return C, pointwise_map_host(C, P1[:, :k_final], P2[:, :k_final])
