"""Stage 5, the host -> device bridge: numpy spectra and meshes made into the padded JAX arrays
that the kernels' per-bucket programs take (:mod:`~jghks.bridge.batching`)."""
