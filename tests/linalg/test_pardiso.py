"""The optional MKL PARDISO inertia (``pip install 'jghks[fast]'``): its certified LDL^T counts
equal SuperLU's and the dense eigenvalues' on Delta0 and Delta1 pencils, a count it cannot
certify (a point on an eigenvalue) is left to SuperLU's refusal, and without it every count
still comes from SuperLU. Skipped where pypardiso / MKL are not installed (CI installs the
test extra only); the SuperLU path is tested everywhere."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import jghks
from jghks.linalg import pardiso
from jghks.mesh import shapes
from jghks.spectra import inertia

needs_pardiso = pytest.mark.skipif(not pardiso.available(),
                                   reason="pypardiso / MKL not installed (jghks[fast])")


def _pencils():
    torus = shapes.torus(12, 6)
    square = shapes.square(10, jitter=0.2, seed=3)
    return {"torus Delta0": jghks.laplacian0(torus), "torus Delta1": jghks.laplacian1(torus),
            "square Delta1 relative": jghks.laplacian1(square, bc="relative"),
            "square Delta0 dirichlet": jghks.laplacian0(square, bc="dirichlet")}


PENCILS = _pencils()


@needs_pardiso
@pytest.mark.parametrize("name", list(PENCILS))
def test_pardiso_counts_equal_the_dense_eigenvalues_and_superlu(name, monkeypatch):
    K, M = PENCILS[name]
    ev = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    gaps = [0.5 * (a + b) for a, b in zip(ev[:-1], ev[1:]) if b - a > 1e-6 * max(b, 1.0)]
    taus = [gaps[i] for i in np.linspace(0, len(gaps) - 1, 3).astype(int)]
    for tau in taus:
        want = int(np.sum(ev < tau))
        neg, pos = pardiso.inertia(K - tau * M, inertia.INERTIA_BACKWARD_TOL)
        assert (neg, neg + pos) == (want, K.shape[0])
        monkeypatch.setattr(inertia, "PARDISO_MIN", 0)  # count_below through PARDISO
        assert inertia.count_below(K, M, tau) == want
        monkeypatch.setattr(inertia, "PARDISO_MIN", 10**12)  # and through SuperLU
        assert inertia.count_below(K, M, tau) == want


@needs_pardiso
def test_a_point_on_an_eigenvalue_is_not_counted_by_pardiso(monkeypatch):
    """The constant is in Delta0's kernel: at tau = 0 the matrix is singular. PARDISO's
    factor of it has a zero pivot (uncounted or perturbed): not an inertia, so count_below
    answers there as SuperLU alone does (a count it certified, or its refusal)."""
    K, M = PENCILS["torus Delta0"]
    with pytest.raises(pardiso.Unreliable):
        pardiso.inertia(K.tocsr(), inertia.INERTIA_BACKWARD_TOL)

    def answer():
        try:
            return inertia.count_below(K, M, 0.0)
        except jghks.SolverError as exc:
            return type(exc)

    monkeypatch.setattr(inertia, "PARDISO_MIN", 0)
    through_pardiso = answer()
    monkeypatch.setattr(pardiso, "available", lambda: False)
    assert through_pardiso == answer()


def test_without_pardiso_counts_come_from_superlu(monkeypatch):
    K, M = PENCILS["torus Delta1"]
    ev = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    gaps = [i for i in range(20, len(ev) - 1) if ev[i + 1] - ev[i] > 1e-6 * ev[i + 1]]
    tau = 0.5 * (ev[gaps[0]] + ev[gaps[0] + 1])  # the middle of a real gap past 20
    monkeypatch.setattr(inertia, "PARDISO_MIN", 0)
    monkeypatch.setattr(pardiso, "available", lambda: False)
    assert inertia.count_below(K, M, tau) == int(np.sum(ev < tau))


def test_finding_mkl_does_not_search_the_environment():
    """pypardiso finds MKL by a recursive glob of the whole environment unless told where it
    is (12 s per solver on a 1M-vertex run). ``available`` points it at the ``mkl`` wheel's
    library first: in a fresh process where that glob fails, PARDISO still loads, and no glob
    runs. Needs the ``mkl`` wheel (what ``jghks[fast]`` installs)."""
    import subprocess
    import sys

    if pardiso.mkl_runtime() is None:
        pytest.skip("the mkl wheel is not installed (jghks[fast])")
    code = (
        "import glob, os\n"
        "os.environ.pop('PYPARDISO_MKL_RT', None)\n"
        "def refuse(*a, **k):\n"
        "    raise AssertionError('glob.glob called: ' + repr(a))\n"
        "glob.glob = refuse\n"
        "import ctypes.util\n"
        "ctypes.util.find_library = lambda name: None\n"
        "from jghks.linalg import pardiso\n"
        "assert pardiso.available(), 'PARDISO did not load'\n"
        "import numpy as np, scipy.sparse as sp\n"
        "A = sp.diags([-1.0, 2.0, 3.0]).tocsr()\n"
        "assert pardiso.inertia(A, 1e-10) == (1, 2)\n"
        "print('ok')\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr[-2000:]


@needs_pardiso
def test_one_off_cotan_solves_by_pardiso_give_the_same_harmonic_forms(monkeypatch):
    """The harmonic forms' one solve with the cotan matrix goes to PARDISO from
    ``FEW_SOLVES_PARDISO_MIN`` vertices on: the same forms as through CHOLMOD / SuperLU."""
    from jghks.operators import laplacians
    from jghks.spectra import coexact

    mesh = shapes.torus(30, 12)
    pencil = laplacians.laplacian1(mesh)
    used = []
    real = pardiso.solve_spd

    def spy(A, B, threads=1):
        used.append(A.shape)
        return real(A, B, threads)

    monkeypatch.setattr(pardiso, "solve_spd", spy)
    forms = {}
    for least in (0, 10**12):
        monkeypatch.setattr(coexact, "FEW_SOLVES_PARDISO_MIN", least)
        forms[least] = coexact.harmonic_forms(coexact.CoexactProblem(mesh, pencil), 2)
    assert used == [(mesh.n_verts, mesh.n_verts)]
    a, b = forms[0], forms[10**12]
    M = pencil.mass
    # the same space (the bases may differ by a rotation): b's projection onto a keeps b
    np.testing.assert_allclose(a @ (a.T @ (M @ b)), b, atol=1e-10)


@needs_pardiso
def test_pardiso_refuses_to_factor_an_indefinite_matrix_as_positive_definite():
    import scipy.sparse as sp

    A = sp.diags([2.0, -1.0, 3.0]).tocsr()
    with pytest.raises(pardiso.Unreliable):
        pardiso.solve_spd(A, np.ones(3))
