"""Stage 3, spectra (host numpy/scipy, float64): the smallest eigenpairs of the Laplacians.

- :mod:`~jghks.spectra.spectrum`: :class:`Spectrum`, the hand-off to the JAX kernels, and its
  typed solve record (:mod:`~jghks.spectra.record`, :class:`SolveRecord`);
- :mod:`~jghks.spectra.solvers`: the solvers as frozen objects (:class:`Auto`,
  :class:`ShiftInvert` with :class:`Lanczos` or :class:`Arpack`, :class:`Dense`,
  :class:`PlainEigsh`), passed as ``solver=``;
- :mod:`~jghks.spectra.solve`: the eigenpairs of any (stiffness, mass) pencil: shift-invert Lanczos
  (:func:`eigenpairs`); :mod:`~jghks.spectra.inertia`: certified inertia counts
  (:func:`count_below`) and real gaps;
- :mod:`~jghks.spectra.components`: meshes of several components, one at a time;
- :mod:`~jghks.spectra.delta0`: :func:`spectrum0`;
- :mod:`~jghks.spectra.coexact`, :mod:`~jghks.spectra.exact_sequence`: Delta1 as the union of
  its exact part (from Delta0) and its harmonic and co-exact part;
- :mod:`~jghks.spectra.delta1`: :func:`spectrum1`, :func:`spectra01`.
"""

from .delta0 import spectrum0 as spectrum0
from .delta1 import spectra01 as spectra01, spectrum1 as spectrum1
from .inertia import count_below as count_below
from .solve import eigenpairs as eigenpairs
from .solvers import (
    Arpack as Arpack,
    Auto as Auto,
    Dense as Dense,
    Lanczos as Lanczos,
    PlainEigsh as PlainEigsh,
    ShiftInvert as ShiftInvert,
)
from .record import SolveRecord as SolveRecord
from .spectrum import SolverError as SolverError, Spectrum as Spectrum
