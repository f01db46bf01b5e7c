"""The kernels' tests run on fixed spectra, never the eigensolver: the spectra of a few tiny meshes
computed ONCE per test run by a dense ``scipy.linalg.eigh`` of each mesh's pencil
(``jghks.laplacian0`` / ``jghks.laplacian1``), so ``pytest tests/kernels`` takes seconds and a
failure here is a kernel's, not a solver's. The solver entry points are switched off while these
tests run (``_no_eigensolver``), and ``tests/package/test_layout.py`` checks that no file here
imports ``jghks.api`` or ``jghks.cli``."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import jghks
from jghks.mesh import shapes
from jghks.spectra.spectrum import Spectrum

#: name -> how to build the mesh; the spectra hold KMAX pairs (or every pair of a smaller mesh)
MESHES = {
    "square9": lambda: shapes.square(9, jitter=0.2, seed=1),
    "pose_a": lambda: shapes.square(12, jitter=0.2, seed=1),
    "pose_b": lambda: shapes.square(12, jitter=0.2, seed=2),
    "pose_c": lambda: shapes.square(13, jitter=0.2, seed=3),  # another size, the same bucket
    "torus16": lambda: shapes.torus(16, 8),  # beta1 = 2
    "torus14": lambda: shapes.torus(14, 7),
}
KMAX = 40


def _signs(X: np.ndarray) -> np.ndarray:
    """The solvers' convention: the entry of largest magnitude of each column is positive."""
    rows = np.abs(X).argmax(axis=0)
    return X * np.where(X[rows, np.arange(X.shape[1])] < 0, -1.0, 1.0)


def dense_spectrum(pencil, k: int) -> Spectrum:
    """The k smallest pairs of ``pencil`` by dense LAPACK, embedded on every degree of freedom,
    eigenvalues clipped at 0 within round-off (as the solvers return them)."""
    K, M = pencil.stiffness.toarray(), pencil.mass.toarray()
    k = min(k, len(K))
    evals, evecs = scipy.linalg.eigh(K, M, subset_by_index=[0, k - 1])
    evals = np.where(evals < 1e-10 * max(evals[-1], 1e-300), 0.0, evals)
    return Spectrum(evals, pencil.embed(_signs(evecs)), pencil.degree)


class FixedSpectra:
    """``fixed(name, k0, k1, hodge0=...)`` -> (mesh, spectrum0 or None, spectrum1 or None): the
    first k0 / k1 pairs of the dense spectra of ``MESHES[name]``, computed on first use and kept
    for the rest of the run."""

    def __init__(self):
        self._meshes: dict = {}
        self._spectra: dict = {}

    def mesh(self, name: str) -> jghks.Mesh:
        if name not in self._meshes:
            self._meshes[name] = MESHES[name]()
        return self._meshes[name]

    def _full(self, name: str, degree: int, hodge0: str) -> Spectrum:
        key = (name, degree, hodge0)
        if key not in self._spectra:
            mesh = self.mesh(name)
            pencil = (jghks.laplacian0(mesh, hodge0=hodge0) if degree == 0
                      else jghks.laplacian1(mesh, hodge0=hodge0))
            self._spectra[key] = dense_spectrum(pencil, KMAX)
        return self._spectra[key]

    def __call__(self, name: str, k0: int | None = None, k1: int | None = None, *,
                 hodge0: str = "mixed"):
        out = []
        for degree, k in ((0, k0), (1, k1)):
            if k is None:
                out.append(None)
                continue
            full = self._full(name, degree, hodge0)
            assert k <= full.k, f"the fixed spectra hold {full.k} pairs of {name}"
            out.append(Spectrum(full.evals[:k], full.evecs[:, :k], degree))
        return (self.mesh(name), *out)


@pytest.fixture(scope="session")
def fixed_spectra() -> FixedSpectra:
    return FixedSpectra()


@pytest.fixture(autouse=True)
def _no_eigensolver(monkeypatch):
    """Any call of the solvers from a kernel test fails: use ``fixed_spectra``."""
    import jghks.spectra
    import jghks.spectra.delta0
    import jghks.spectra.delta1
    import jghks.spectra.solve

    def refuse(*args, **kwargs):
        raise AssertionError("tests/kernels run on the fixed spectra of tests/kernels/conftest.py"
                             " (fixed_spectra), not on the eigensolver")

    for module, names in (
            (jghks, ("spectrum0", "spectrum1", "spectra01", "eigenpairs")),
            (jghks.spectra, ("spectrum0", "spectrum1", "spectra01", "eigenpairs")),
            (jghks.spectra.delta0, ("spectrum0",)),
            (jghks.spectra.delta1, ("spectrum1", "spectra01")),
            (jghks.spectra.solve, ("eigenpairs", "shift_invert"))):
        for name in names:
            monkeypatch.setattr(module, name, refuse, raising=False)
