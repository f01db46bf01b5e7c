"""Stage 5, the host -> device bridge: a mesh and its numpy spectra made into the arrays the pure
kernels take. The one place where host data meets JAX:

- :mod:`~jghks.bridge.geometry`: :func:`face_geometry` (frames, gradients, vertex slots of a
  mesh, as a :class:`jghks.FaceGeometry`), :func:`face_frames`, :func:`whitney_barycenter`;
- :mod:`~jghks.bridge.padding`: :class:`Buckets`, :func:`pad_spectrum`, :func:`pad_geometry`:
  sizes padded to buckets, so that meshes of similar size share one compiled program;
- :mod:`~jghks.bridge.batching`: :func:`pad_inputs`, the per-bucket program run and cut back
  (:func:`signatures_padded`), and the compile warmer (:class:`Warmer`);
- :mod:`~jghks.bridge.descriptors`: :func:`mesh_descriptors` for matching;
- :mod:`~jghks.bridge.compile_cache`: JAX's persistent compile cache, opt-in
  (:func:`jghks.enable_compile_cache`).

Nothing is imported here: the command line reads :mod:`~jghks.bridge.compile_cache` before JAX
is imported (JAX reads its cache settings at import), so this package must not import JAX.
"""
