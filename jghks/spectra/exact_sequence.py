"""Delta1 through the exact sequence: the exact part from Delta0, the harmonic and co-exact part
from a much sparser problem (:mod:`jghks.spectra.coexact`), split at a point tau counted by
inertia (see :func:`exact_sequence`).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses

import numpy as np

from ..linalg import lanczos
from ..operators import laplacians
from . import coexact, inertia, solve as pencil_solve
from ..operators.pencil import Pencil
from .delta0 import solve0
from .record import SolveRecord
from .solvers import Lanczos, ShiftInvert, sparse_part
from .spectrum import SolverError, Spectrum, check_k

def exact_sequence(mesh, pencil1: Pencil, k, spec0, info, solver: ShiftInvert = ShiftInvert(),
                   threads=None, delta0_k=None):
    """Delta1's k smallest eigenpairs as the union of two smaller problems, split at a point tau.

    Inertia counts (Sylvester) say how many eigenvalues of each part lie below tau: the nonzero
    Delta0 eigenvalues (the exact forms) and the harmonic + co-exact ones (``S``, minus the
    known kernel rank(d0)). tau is chosen, from Weyl's law and then the counts, so that the two
    together hold at least k; each part then computes exactly its own count, no more, and must
    find all of them below tau, which is the completeness check. So nothing is computed twice
    and no guess of the exact/co-exact split is needed (``solver.check_count`` has no effect
    here: the counts are how the work is divided). ``solver`` is a :class:`ShiftInvert`.

    The two parts are independent, so with ``threads=2`` the Delta0 part runs in a second
    thread beside the co-exact one (each BLAS call stays single-threaded; numpy, CHOLMOD and
    SuperLU release the GIL). ``delta0_k``: also return that many Delta0 pairs (the HKS needs
    them), computed in the same job.

    Returns ``(evals, evecs, spectrum0)`` with the Delta0 spectrum that was used or computed.
    """

    solver = sparse_part(solver, "method='exact-sequence'")
    threads = solver.thread_count() if threads is None else int(threads)
    if threads not in (1, 2):
        raise ValueError(f"threads must be 1 or 2, got {threads!r}")
    info.threads = threads
    bc, bc0, kind = pencil1.bc, pencil1.bc0, pencil1.hodge0
    keep = pencil1.keep
    check_k(k, pencil1.n)
    prob = coexact.CoexactProblem(mesh, pencil1, solver.factorization)
    pencil0 = laplacians.laplacian0(mesh, bc=bc0, hodge0=kind)
    K0, M0 = pencil0
    beta0 = K0.shape[0] - prob.rank_d0  # zero modes of that Delta0
    harmonic = coexact.kernel_dimension_of_S(mesh, bc, pencil1.n) - prob.rank_d0
    info.harmonic_expected = harmonic

    def solve_delta0():
        """``delta0_k`` Delta0 pairs, certified; beside the co-exact part when threads == 2,
        so with no third thread for its count."""
        return solve0(mesh, pencil0, int(delta0_k), blas_threads=None,
                      solver=dataclasses.replace(solver, threads=1) if threads == 2 else solver)

    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        run = pool.submit if threads == 2 else _run_now

        def count1(tau):
            return inertia.count_below(prob.S, prob.M, tau) - prob.rank_d0

        made = {"vertex": 0, "edge": 0}  # the inertia counts the split point took
        ahead = None  # the harmonic + co-exact part, solved beside Delta0 at the first guess
        solved_here = False
        if delta0_k is not None and spec0 is None and solver.check_count:
            # Delta0 first, in the other thread (its solve is certified by its own count):
            # below any tau that its pairs reach past, the exact part's count is read off its
            # eigenvalues, so the split point costs edge counts only. The first of them, at
            # the Weyl estimate, and the harmonic + co-exact part at that point run beside the
            # Delta0 solve; the guess stands if the two counts together reach k (every pair
            # below it is then computed, whatever the total), else the split point is searched
            # as below, with Delta0's count still read off its pairs.
            tau_first = _first_guess(k, mesh.total_area)
            job0 = run(solve_delta0)
            solved_here = True
            made["edge"] += 1
            try:
                first = count1(tau_first)
            except SolverError:  # tau on an eigenvalue: the search moves off it
                first = None
            if first is not None and first <= k * (1.0 + SPLIT_SLACK) + 8:
                sub = SolveRecord()
                lam_c, forms_c = _harmonic_and_coexact(
                    mesh, prob, bc, first, harmonic, tau_first, solver=solver, info=sub)
                ahead = (lam_c, forms_c, sub)
            spec0 = job0.result()

            def counts(tau):
                if tau == tau_first:
                    if first is None:
                        raise SolverError(f"inertia count at tau={tau:.6g} failed")
                    c1 = first
                else:
                    made["edge"] += 1
                    c1 = count1(tau)
                c0 = _count_from_spectrum(spec0, tau)
                if c0 is None:  # tau past Delta0's pairs, or on one of them: count it
                    made["vertex"] += 1
                    c0 = inertia.count_below(K0, M0, tau)
                return c0 - beta0, c1

            if ahead is not None:
                c = counts(tau_first)
                if sum(c) >= k:
                    tau, (n_exact, n_other) = tau_first, c
                else:
                    ahead = None
        else:
            def counts(tau):
                made["vertex"] += 1
                made["edge"] += 1
                c0 = run(inertia.count_below, K0, M0, tau)
                c1 = count1(tau)
                return c0.result() - beta0, c1

        if ahead is None:
            tau, (n_exact, n_other) = _split_point(k, counts, mesh.total_area)
        info.split = {"tau": float(tau), "exact": n_exact, "harmonic+coexact": n_other,
                      "inertia_counts": made, "coexact_beside_delta0": ahead is not None}
        n0 = n_exact + beta0

        def delta0_part():
            """Every nonzero Delta0 eigenpair below tau (and ``delta0_k`` pairs when asked),
            reused from the hint when it has them."""
            if _prefix_below(spec0, bc0, kind, n0, tau, delta0_k):
                return spec0, not solved_here
            if delta0_k is not None and delta0_k > n0:
                s = solve_delta0()
                if not _prefix_below(s, bc0, kind, n0, tau, None):
                    raise SolverError(f"Delta0 disagrees with the inertia at {tau:.6g}")
                return s, False
            sub0 = SolveRecord.of(pencil0)
            ev0, X0 = _pairs_below(K0, M0, n0, tau, solver=solver, info=sub0)
            return Spectrum(ev0, pencil0.embed(X0), 0, sub0), False

        if ahead is not None:
            (lam_c, forms_c, sub), ahead = ahead, None  # the forms are held once, here
            spec0, reused = delta0_part()  # Delta0's pairs cover tau: nothing left to solve
        else:
            job0 = run(delta0_part)
            # harmonic + co-exact part: every eigenpair of (S, M1) on the complement below tau
            sub = SolveRecord()
            lam_c, forms_c = _harmonic_and_coexact(
                mesh, prob, bc, n_other, harmonic, tau, solver=solver, info=sub)
            spec0, reused = job0.result()
    info.delta0 = {"k": spec0.k, "reused": reused,
                      "count_check": spec0.info.count_check,
                      "driver": spec0.info.driver}
    head = Spectrum(np.asarray(spec0.evals)[:n0], np.asarray(spec0.evecs)[:, :n0], 0, spec0.info)
    lam_e, forms_e = coexact.exact_forms(mesh, head, keep)
    if len(lam_e) != n_exact:
        raise SolverError(f"{len(lam_e)} nonzero Delta0 eigenvalues below {tau:.6g} where the "
                          f"inertia says {n_exact}")
    if sub.sigma is not None:
        info.sigma, info.factorization = sub.sigma, sub.factorization
    info.coexact = {"k": len(lam_c), "count_check": sub.count_check, "driver": sub.driver}
    if sub.face_iteration is not None:
        info.coexact["face_iteration"] = sub.face_iteration
    if sub.harmonic is not None:
        info.harmonic = sub.harmonic
    # the inertia counts at tau against what the two parts computed below it
    info.count_check = {"tau": float(tau), "inertia": n_exact + n_other,
                           "computed": len(lam_e) + len(lam_c)}
    n_harm = int(np.sum(lam_c <= 1e-8 * max(float(tau), 1e-300)))
    if n_harm != harmonic:
        raise SolverError(f"found {n_harm} harmonic 1-forms where the topology says {harmonic}")
    vals, vecs, _ = coexact.merge(lam_e, forms_e, lam_c, forms_c, k)
    del forms_e, forms_c  # the merged copy is all that is kept
    info.min_eval_raw = sub.min_eval_raw or 0.0
    info.min_eval_raw_relative = sub.min_eval_raw_relative or 0.0
    return vals, pencil_solve.canonical_signs(vecs), spec0


class _Done:
    """The result of a call made at once, with the interface of a future."""

    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


def _run_now(fn, *args):
    return _Done(fn(*args))


def _prefix_below(spec0, bc0, kind, n0, tau, at_least):
    """Whether the Delta0 spectrum ``spec0`` (checked when it was computed) holds exactly n0
    eigenvalues below tau as its first n0, and at least ``at_least`` pairs."""
    if spec0 is None or spec0.info.bc != bc0 or spec0.info.hodge0 != kind:
        return False
    if spec0.k < max(n0, at_least or 0):
        return False
    ev = np.asarray(spec0.evals)
    return ((n0 == 0 or float(ev[n0 - 1]) < tau * (1 + TAU_RTOL))
            and (spec0.k == n0 or float(ev[n0]) >= tau * (1 - TAU_RTOL)))


#: Relative width at which the search for the split point stops narrowing a bracket: then a
#: cluster straddles k and the parts compute all of it (narrowing to 1e-6 took 46
#: factorizations on 12 identical spheres, k = 40).
SPLIT_RTOL = 1e-2

#: The split point's counts may exceed k by this fraction (and 8): on symmetric meshes the count
#: jumps by whole clusters.
SPLIT_SLACK = 0.3

#: Computed eigenvalues within this relative distance of tau count on either side of it (they
#: are accurate to ~1e-12; the inertia count decides which of them are below tau).
TAU_RTOL = 1e-9


def _below(ev: np.ndarray, tau: float) -> tuple[int, int]:
    """(computed eigenvalues certainly below tau, those below or within round-off of it)."""
    return int(np.sum(ev < tau * (1 - TAU_RTOL))), int(np.sum(ev < tau * (1 + TAU_RTOL)))


def _first_guess(k, area) -> float:
    """15 % above Weyl's law for 1-forms on a surface, N(lam) ~ area lam / (2 pi): the middle
    of the counts :func:`_split_point` accepts, [k, 1.3 k + 8], so that one count is typical
    even where whole clusters make the count jump (10 % fell short on the round sphere)."""
    return 2.0 * np.pi * k / area * 1.15


def _count_from_spectrum(spec0, tau) -> int | None:
    """The number of Delta0 eigenvalues below tau, read off the certified pairs ``spec0`` (the
    k smallest, checked by an inertia count when they were solved), or None where they cannot
    say: tau at or past the largest of them, or within round-off of one."""
    ev = np.asarray(spec0.evals)
    if len(ev) == 0 or not float(ev[-1]) > tau * (1 + TAU_RTOL):
        return None
    lo, hi = _below(ev, tau)
    return lo if lo == hi else None


def _split_point(k, counts, area, slack=SPLIT_SLACK):
    """A point tau with ``sum(counts(tau)) >= k`` and not much more (at most k (1 + slack) + 8).

    Starts at :func:`_first_guess` (Weyl's law; the boundary terms of the exact and the
    co-exact part cancel), then rescales by the counts and
    bisects (in log tau) once bracketed; one or two counts are typical. The slack is generous
    because on symmetric meshes the count jumps by whole clusters.
    """
    tau = _first_guess(k, area)
    lo, hi, best = 0.0, np.inf, None
    for _ in range(40):
        try:
            c = counts(tau)
        except SolverError:  # tau on (or within round-off of) an eigenvalue: move off it
            tau *= 1.0 + 1e-4
            continue
        total = sum(c)
        if total >= k:
            hi, best = tau, (tau, c)
            if total <= k * (1.0 + slack) + 8:
                return best
        else:
            lo = tau
        if best is not None and hi - lo <= SPLIT_RTOL * hi:
            break  # the count jumps past k (1 + slack) + 8 by a whole cluster: take hi
        if lo > 0.0 and np.isfinite(hi):
            tau = np.sqrt(lo * hi)
        else:  # N grows about linearly in tau: aim 10 % past k
            tau *= min(4.0, max(0.25, 1.1 * k / max(total, 1)))
            if lo > 0.0 and tau <= lo or np.isfinite(hi) and tau >= hi:
                tau = np.sqrt(lo * hi) if lo > 0.0 else 0.5 * hi
    if best is None:
        raise SolverError("could not find a point with k eigenvalues below it")
    return best


def _harmonic_and_coexact(mesh, prob, bc, n_other, harmonic, tau, *, solver: ShiftInvert,
                          info):
    """Every harmonic and co-exact eigenpair below tau (``n_other`` of them, ``harmonic`` of
    them zero): the co-exact ones on faces (:class:`coexact.FaceProblem`), the harmonic ones as
    the top of the projected edge operator; small problems densely, and the edge problem for
    everything when the face iteration stalls or the iteration is :class:`Arpack`."""

    dim_other = prob.M.shape[0] - prob.rank_d0
    n_co = n_other - harmonic
    m_extra = pencil_solve.default_margin(n_co, solver)
    iteration = solver.iteration

    def on_edges(factored=None):
        return _pairs_below(
            prob.S, prob.M, n_other, tau, solver=solver, info=info, project=prob.project,
            dim=dim_other, dense=lambda: _dense_coexact(prob, n_other, info), factored=factored)

    if n_other == 0:
        return np.zeros(0), np.zeros((prob.M.shape[0], 0))
    if (n_other + m_extra >= dim_other - 1 or not isinstance(iteration, Lanczos) or n_co == 0
            or not solver.coexact_on_faces):
        return on_edges()
    # sigma of the order of the first eigenvalue, not 1e-2 of it: the face operator's
    # difference then loses about two digits at tau instead of four (see FaceProblem)
    sigma = -pencil_solve.pencil_scale(prob.S, prob.M)
    solve = pencil_solve.factor_shifted(prob.S, prob.M, sigma, solver.factorization, info)
    face = coexact.FaceProblem(mesh, prob, bc, sigma, solve)
    rng = np.random.default_rng(0)
    lam = forms = None  # stays None unless an attempt delivers every co-exact pair below tau
    stalled = "3 attempts found too few co-exact pairs below tau"
    for _attempt in range(3):
        nev = n_co + m_extra
        if nev >= face.dim - 1:
            stalled = f"{nev} pairs wanted of a {face.dim}-dimensional face problem"
            break
        v0 = face.deflate(rng.standard_normal((face.n, iteration.block)))
        ncv = min(face.n - 2 * iteration.block, max(int(iteration.ncv_factor * nev) + 1, 20))
        try:
            theta, Y = lanczos.largest_eigenpairs(face.op, None, nev, ncv, v0, nconv=n_co,
                                                  tol=iteration.tol,
                                                  max_restarts=iteration.max_restarts)
        except lanczos.LanczosNoConvergence as exc:
            stalled = f"no convergence ({exc})"
            break
        lam_all = sigma + 1.0 / theta
        lo, hi = _below(lam_all, tau)
        info.count_check = {"tau": float(tau), "expected": n_other,
                               "computed_below": lo + harmonic, "computed_near": hi - lo}
        if lo <= n_co <= hi and lam_all[0] > 0:
            info.driver = "lanczos on faces"
            lam, forms = lam_all[:n_co], face.forms(Y[:, :n_co])
            break
        info.retried()
        m_extra = 2 * m_extra + 8
    if lam is None:  # the face iteration did not deliver: the edge problem for everything
        info.face_iteration = f"stalled: {stalled}; solved on edges"
        return on_edges((sigma, solve))
    if harmonic:
        H = coexact.harmonic_forms(prob, harmonic)
        if H is not None:
            lam_h = np.zeros(harmonic)
            info.harmonic = {"k": harmonic, "driver": "tree-cotree cohomology, projected"}
        else:  # theta = 1 / |sigma| for every harmonic form, twice the first co-exact one's
            sub = SolveRecord()
            lam_h, H = _pairs_below(
                prob.S, prob.M, harmonic, 0.5 * float(lam[0]), solver=solver, info=sub,
                project=prob.project, dim=dim_other, factored=(sigma, solve))
            info.harmonic = {"k": len(lam_h), "count_check": sub.count_check,
                             "driver": "lanczos on edges"}
        lam, forms = np.concatenate([lam_h, lam]), np.concatenate([H, forms], axis=1)
    info.min_eval_raw = float(lam[0])
    info.min_eval_raw_relative = float(lam[0] / tau)
    return lam, forms


def _pairs_below(K, M, expected, tau, *, solver: ShiftInvert, info,
                 project=None, dim=None, dense=None, factored=None):
    """All ``expected`` eigenpairs of ``K x = lam M x`` below ``tau`` (the number known from an
    inertia count), restricted to the range of ``project`` when given (``dim`` its dimension).
    They must all come out below tau: one missing means the iteration skipped it."""
    n = K.shape[0]
    dim = n if dim is None else dim
    if expected == 0:
        return np.zeros(0), np.zeros((n, 0))
    m_extra = pencil_solve.default_margin(expected, solver)
    if expected + m_extra >= dim - 1:
        if dense is not None:
            ev, X = dense()
        else:
            ev, X = pencil_solve.dense(K, M, expected)
            ev, X = pencil_solve.clean(ev, X, M, info, K)
        info.count_check = {"tau": float(tau), "expected": expected,
                               "computed_below": int(np.sum(ev < tau))}
        return ev[:expected], X[:, :expected]
    if factored is None:
        sigma = pencil_solve.default_shift(K, M)
        solve = pencil_solve.factor_shifted(K, M, sigma, solver.factorization, info)
    else:  # a factorization of K - sigma M made for something else
        sigma, solve = factored
    for _attempt in range(3):
        sub = info.copy()
        ev, X = pencil_solve.shift_invert(K, M, expected, sigma, solve, margin=m_extra,
                                    iteration=solver.iteration, info=sub, count=None,
                                    project=project, nconv=expected)
        info.take(sub)
        lo, hi = _below(ev, tau)
        found = hi
        info.count_check = {"tau": float(tau), "expected": expected, "computed_below": lo,
                               "computed_near": hi - lo}
        if lo <= expected <= hi:
            return ev[:expected], X[:, :expected]
        info.retried()
        m_extra = 2 * m_extra + 8
        if expected + m_extra >= dim - 1:
            break
    raise SolverError(
        f"the eigensolver found {found} eigenvalues below {tau:.6g} where the inertia count "
        f"says {expected}; raise the margin (solver=jghks.ShiftInvert(margin=...)), or use "
        "method='direct'."
    )


def _dense_coexact(prob, kc, info):
    import scipy.linalg

    S, M = prob.S.toarray(), prob.M.toarray()
    # restrict to the complement: an M-orthonormal basis of ker(B^T)
    Q = scipy.linalg.null_space(prob.B.T.toarray())
    ev, Y = scipy.linalg.eigh(Q.T @ S @ Q, Q.T @ M @ Q)
    X = Q @ Y
    ev, X = pencil_solve.clean(ev, X, prob.M, info, prob.S)
    return ev[:kc], X[:, :kc]
