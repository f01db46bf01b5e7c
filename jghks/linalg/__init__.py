"""Stage 0, shared sparse linear algebra (host numpy/scipy), below both the operators' users and
the spectra: sparse factorizations (:mod:`~jghks.linalg.factor`: CHOLMOD through cholespy,
SuperLU as the fallback) and the block thick-restart Lanczos iteration
(:mod:`~jghks.linalg.lanczos`). Nothing here knows about meshes.
"""
