"""The keys of a result (`jghks compute` .npz files, `jghks batch` entries), with what each
holds; importable without JAX (the command line's help lists them)."""

#: What :func:`jghks.compute_signatures` returns (and ``jghks compute`` writes), with shapes.
OUTPUT_KEYS = {
    "evals0": "(k0,) Delta0 eigenvalues",
    "evals1": "(k1,) Delta1 eigenvalues",
    "ts": "(t,) time scales of the GHKS (Sun et al. rule on the Delta1 spectrum, or given)",
    "hks_ts": "(t,) time scales of the HKS (the rule on the Delta0 spectrum, or shared/given)",
    "hks": "(t, v) heat kernel signature",
    "hks_scaled": "(t, v) HKS divided by the heat trace",
    "ghks_smaller": "(t, f) smaller eigenvalue of K1 at each face barycenter",
    "ghks_larger": "(t, f) larger eigenvalue of K1",
    "ghks_trace": "(t, f) trace of K1",
    "ghks_det": "(t, f) determinant of K1",
    "ghks_<inv>_normalized": "(t, f) invariant divided by int tr K1(t)",
    "ghks_<inv>_vertex": "(t, v) normalized invariant, area-weighted average of incident faces",
    "ghks_integrated_trace": "(t,) int tr K1(t) (-> beta1 for large t)",
    "verts": "(v, 3)", "faces": "(f, 3)", "areas": "(f,)",
    "vertex_map": "(v,) index of the input file's vertex each vertex came from (repairs)",
    "face_map": "(f,) index of the input triangle each face came from (repairs)",
    "metadata": "JSON string: parameters, stars used, library versions, mesh SHA-256, timings",
}
