"""Stage 6, the Python API (host + JAX): a mesh in, its spectra and signatures out.

- :mod:`~jghks.api.compute`: :func:`compute_signatures` (what ``jghks compute`` computes),
  :func:`signatures_batch` (many meshes through one compiled program per size bucket);
- :mod:`~jghks.api.compute_hks`: :func:`compute_hks`, the HKS alone (no Delta1 solve);
- :mod:`~jghks.api.resources`: the memory estimate checked before solving.
"""
