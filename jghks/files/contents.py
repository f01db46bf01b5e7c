"""What a result file holds (a `jghks compute` .npz, a `jghks batch` entry), and the arrays
derived from it on request.

A file stores the **primary** arrays only, the big ones in float32 by default:

- ``hks_scaled`` (t, v) and ``ghks_smaller_normalized``, ``ghks_larger_normalized`` (t, f): the
  ratios, of order 1/area at every t, so that float32 neither underflows nor overflows where
  float64 would not (the raw HKS and GHKS decay like exp(-lam_1 t));
- the small ones in float64: ``evals0``, ``evals1``, ``ts``, ``hks_ts``,
  ``ghks_integrated_trace`` (t,), ``verts``, ``areas``; ``faces`` and the maps as integers.

Everything else follows from them exactly (to float32 round-off), as :func:`complete` computes:
``hks = hks_scaled * sum_i exp(-lam_i t)`` over ``evals0`` (the heat trace the scaled HKS was
divided by); with ``I(t) = ghks_integrated_trace``, an invariant ``X`` of K1 is
``X_normalized * I``, ``trace = smaller + larger`` and ``det = smaller * larger`` (so
``det_normalized = smaller_normalized * larger_normalized * I``); ``X_vertex`` is the
area-weighted average of ``X_normalized`` over the faces around each vertex. This is what cut
`compute`'s file on spot (11.5k vertices, 100 time scales) from 192 MB to about 24 MB
(experiments/README.md); ``--keys all`` (``keys="all"``) stores every key, ``--float64`` the
big arrays in float64.
"""

from __future__ import annotations

import numpy as np

from ..options import GHKS_INVARIANTS as INVARIANTS, PRIMARY_KEYS, RESULT_KEYS


#: Stored by default (with GHKS).
PRIMARY = (*PRIMARY_KEYS, "metadata")
#: Stored by default by an HKS-only computation (no Delta1 solve).
PRIMARY_HKS = ("evals0", "hks_ts", "hks_scaled", "verts", "faces", "areas", "vertex_map",
               "face_map", "metadata")
#: Every key a result can have, primary and derived (``--keys all``).
ALL = RESULT_KEYS
#: Kept in float64 whatever the file's float type: (t,) or (k,) arrays and the geometry.
SMALL = {"evals0", "evals1", "ts", "hks_ts", "ghks_integrated_trace", "verts", "areas"}


#: Per-vertex keys that follow from other per-vertex ones (the average is linear, so the
#: trace's average is the sum of the eigenvalues' averages; det's is not their product).
VERTEX_SUMS = {"ghks_trace_vertex": ("ghks_smaller_vertex", "ghks_larger_vertex")}


def _summands(key: str, stored) -> tuple[str, ...]:
    """The stored per-vertex keys that ``key`` is the sum of (:data:`VERTEX_SUMS`), or ()."""
    parts = VERTEX_SUMS.get(key, ())
    return parts if parts and all(k in stored for k in parts) else ()


def parse_keys(text: str | None, hks_only: bool = False) -> tuple[str, ...]:
    """``--keys``: None -> the primary keys, ``"all"`` -> every key, else a comma-separated list
    (checked; ``metadata`` is always added)."""
    if text is None:
        return PRIMARY_HKS if hks_only else PRIMARY
    names = ALL if text.strip() == "all" else tuple(k.strip() for k in text.split(",") if k.strip())
    if hks_only:
        names = tuple(k for k in names if not k.startswith(("ghks", "evals1")) and k != "ts")
    unknown = sorted(set(names) - set(ALL))
    if unknown or not names:
        raise ValueError(f"--keys: unknown {unknown or 'empty list'}; choose among "
                         f"{', '.join(ALL)} (or 'all')")
    return tuple(dict.fromkeys([*names, "metadata"]))


def compact(result: dict, keys=PRIMARY, dtype=np.float32) -> dict:
    """The arrays of ``result`` a file stores: ``keys`` (primary or derived, derived ones
    computed here when ``result`` lacks them), big float arrays as ``dtype``."""
    return dict(compact_items(result, keys, dtype))


def compact_items(result: dict, keys=PRIMARY, dtype=np.float32):
    """:func:`compact`'s (key, array) pairs one at a time, each derived and cast as it is
    reached: a writer that consumes them (:func:`write_npz`) holds one cast copy at a time,
    not a copy of everything."""
    for key in keys:
        value = np.asarray(complete(result, [key])[key])
        if value.dtype.kind == "f" and key not in SMALL:
            value = to_float(value, dtype, key)
        yield key, value


def write_npz(file, items) -> None:
    """An uncompressed ``.npz`` (what ``np.savez`` writes; ``np.load`` reads it) of the
    (name, array) ``items``, each written as it comes and then released: with
    :func:`compact_items` the file's float32 copies are made one array at a time. ``file``: a
    path or a binary file opened for writing. Arrays are stored without pickling."""
    import zipfile

    with zipfile.ZipFile(file, mode="w", compression=zipfile.ZIP_STORED,
                         allowZip64=True) as zf:
        for name, value in items:
            with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)
            del value


def to_float(value, dtype, key: str) -> np.ndarray:
    """``value`` cast to the float type ``dtype`` of a file (the .npz, a VTU, a PLY), or a
    ValueError naming ``key`` where that type cannot hold it: finite values that would become
    inf (overflow), or values that would become 0 or subnormal (underflow) though they are not
    negligible next to the array's largest (at least ``finfo(dtype).eps`` times it; smaller
    ones are below the type's round-off of that largest value and may flush to 0). The ratios
    a file stores scale like 1 / area (det like 1 / area^2), so a mesh of extreme size (the
    loader accepts coordinates up to 1e+-100) takes them out of float32's range."""
    value = np.asarray(value)
    info = np.finfo(dtype)
    with np.errstate(over="ignore", under="ignore"):
        cast = value.astype(dtype, copy=False)
    if cast.dtype == value.dtype:
        return cast
    # the checks make boolean and cast-sized temporaries only (no |value| copy of the input)
    finite = np.isfinite(value)
    top = 0.0  # the largest finite magnitude
    if value.size:
        top = max(float(value.max(where=finite, initial=-np.inf)),
                  -float(value.min(where=finite, initial=np.inf)), 0.0)
    if np.any(np.isinf(cast) & finite):
        raise ValueError(
            f"{key} has values up to {top:.3g}, beyond {info.dtype.name}'s range (at most "
            f"{info.max:.3g}): the mesh's size is extreme (the ratios scale like 1 / area); "
            "write the files in float64 (--float64, float64=True) or rescale the mesh to "
            "unit size")
    if top > 0:
        small = np.flatnonzero(np.abs(cast) < info.tiny)  # 0 or subnormal after the cast
        magnitude = np.abs(value.flat[small]) if small.size else np.zeros(0)
        lost = magnitude >= top * info.eps
        if np.any(lost):
            raise ValueError(
                f"{key} has values down to {magnitude[lost].min():.3g}, below "
                f"{info.dtype.name}'s range (they would be stored as 0 or subnormal, under "
                f"{info.tiny:.3g}): the mesh's size is extreme (the ratios scale like 1 / "
                "area); write the files in float64 (--float64, float64=True) or rescale the "
                "mesh to unit size")
    return cast


def complete(data, keys) -> dict:
    """``data`` (a :class:`jghks.Signatures`, or a file's arrays: primary ones and perhaps
    derived ones) as a dict with every key of ``keys`` present: derived arrays computed from
    the primary ones by :class:`jghks.Signatures` in float64, returned in the primary arrays'
    float type. Raises ValueError when what a key needs is not in ``data``."""
    # imported here: the command line reads this module before it configures JAX's cache
    from ..kernels.result import Signatures

    if isinstance(data, Signatures):
        missing = [k for k in keys if k not in data]
        if missing:
            raise ValueError(f"cannot give {missing}: the result has no "
                             f"{sorted(set().union(*(_needs_fields(k) for k in missing)) - set(data))}"
                             " (computed with --hks-only); recompute with the keys wanted")
        return {key: data[key] for key in keys}
    out = dict(data)
    for key in keys:
        if key not in out:
            out[key] = _derive(out, key)
    return out


def _needs_fields(key: str) -> set[str]:
    try:
        return set(_needs(key))
    except ValueError:
        return {key}


def derivable(key: str, stored) -> bool:
    """Whether ``key`` follows from the arrays ``stored`` (names)."""
    if _summands(key, stored):
        return True
    try:
        return key in stored or all(derivable(k, stored) for k in _needs(key))
    except ValueError:
        return False


def sources(key: str, stored) -> set[str]:
    """The stored arrays that ``key`` is computed from (itself where stored)."""
    if key in stored:
        return {key}
    if _summands(key, stored):
        return set(_summands(key, stored))
    return set().union(*(sources(k, stored) for k in _needs(key)))


def _derive(data: dict, key: str) -> np.ndarray:
    parts = _summands(key, data)
    if parts:  # a per-vertex file (--keys ..._vertex)
        return _like(sum(np.asarray(data[k], np.float64) for k in parts), data[parts[0]])
    need = _needs(key)
    missing = [k for k in need if k not in data]
    if missing:
        raise ValueError(f"cannot derive {key!r}: the result has no {missing} (it was written "
                         "with --keys or --hks-only; recompute with the keys wanted)")
    if key.endswith("_vertex"):
        _check_faces(data["faces"], len(data["verts"]))
    model = data["hks_scaled" if key == "hks" else "ghks_smaller_normalized"]
    from ..kernels.result import Signatures  # see complete()

    return _like(Signatures.from_arrays(data)[key], model)


def _needs(key: str) -> tuple[str, ...]:
    if key == "hks":
        return ("hks_scaled", "evals0", "hks_ts")
    if key in PRIMARY:
        raise ValueError(f"{key} is stored, not derived")
    inv, kind = _parse(key)
    base = ("ghks_smaller_normalized", "ghks_larger_normalized", "ghks_integrated_trace")
    return base + (("faces", "areas", "verts") if kind == "vertex" else ())


def _parse(key: str) -> tuple[str, str]:
    parts = key.split("_")
    if len(parts) in (2, 3) and parts[0] == "ghks" and parts[1] in INVARIANTS:
        return parts[1], parts[2] if len(parts) == 3 else "raw"
    raise ValueError(f"unknown result key {key!r} (keys: {', '.join(ALL)})")


def _check_faces(faces, n_verts: int) -> None:
    faces = np.asarray(faces)
    if (faces.dtype.kind not in "iu" or faces.ndim != 2 or faces.shape[1] != 3
            or (faces.size and (faces.min() < 0 or faces.max() >= n_verts))):
        raise ValueError(f"its faces are not (f, 3) indices of its {n_verts} vertices")


def _like(value: np.ndarray, model) -> np.ndarray:
    model = np.asarray(model)
    return value.astype(model.dtype if model.dtype.kind == "f" else np.float64, copy=False)


def pick_times(ts: np.ndarray, n: int) -> np.ndarray:
    """Indices of n time scales spread evenly in log t over ``ts``."""
    if n >= len(ts):
        return np.arange(len(ts))
    targets = np.linspace(np.log(ts[0]), np.log(ts[-1]), n)
    return np.array([int(np.argmin(np.abs(np.log(ts) - x))) for x in targets])


def check_consistent(result: dict, name: str = "result") -> None:
    """ValueError ``"<name> is not a consistent jghks result (<why>)"`` unless the arrays of a
    result agree with one another: ``verts`` (v, 3) finite numbers, ``faces`` (f, 3) integers
    in [0, v), time scales 1-D, non-empty, finite and positive, and every signature of the
    shape its time scales and the mesh give it (:data:`jghks.options.OUTPUT_KEYS`). What
    `render` and `view` check before drawing (a file edited or written by something else
    failed deep inside them, as an internal error)."""
    def refuse(why):
        raise ValueError(f"{name} is not a consistent jghks result ({why})")

    verts, faces = np.asarray(result["verts"]), np.asarray(result["faces"])
    if verts.ndim != 2 or verts.shape[1] != 3 or not np.issubdtype(verts.dtype, np.number):
        refuse(f"verts must be (v, 3) numbers, got {verts.dtype} {verts.shape}")
    if not np.all(np.isfinite(verts)):
        refuse("verts has non-finite coordinates")
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
        refuse(f"faces must be (f, 3) integers, got {faces.dtype} {faces.shape}")
    v, f = len(verts), len(faces)
    if f == 0 or v == 0:
        refuse(f"{v} vertices and {f} faces")
    if faces.min() < 0 or faces.max() >= v:
        refuse(f"face indices span [{faces.min()}, {faces.max()}] but there are {v} vertices")
    lengths = {}
    for key in ("ts", "hks_ts"):
        if key in result:
            ts = np.asarray(result[key])
            if ts.ndim != 1 or len(ts) == 0 or not np.issubdtype(ts.dtype, np.number):
                refuse(f"{key} must be a non-empty 1-D array of time scales, got {ts.shape}")
            if not np.all(np.isfinite(ts) & (ts > 0)):
                refuse(f"{key} has time scales that are not positive and finite")
            lengths[key] = len(ts)
    t, t0 = lengths.get("ts", lengths.get("hks_ts")), lengths.get("hks_ts", lengths.get("ts"))
    for key, value in result.items():
        if key in ("metadata", "ts", "hks_ts", "evals0", "evals1", "verts", "faces"):
            continue
        want = _expected_shape(key, t, t0, v, f)
        shape = np.shape(value)
        if want is not None and shape != want:
            refuse(f"{key} has shape {shape}, but {want} for {t} time scales, {v} vertices and "
                   f"{f} faces")
        if want is not None and not np.issubdtype(np.asarray(value).dtype, np.number):
            refuse(f"{key} holds {np.asarray(value).dtype}, not numbers")


def _expected_shape(key: str, t, t0, v: int, f: int):
    """The shape ``key`` has in a consistent result; None for keys of no known shape."""
    if key in ("hks", "hks_scaled"):
        return (t0, v)
    if key in ("areas", "face_map"):
        return (f,)
    if key == "vertex_map":
        return (v,)
    if key == "ghks_integrated_trace":
        return (t,)
    if key.startswith("ghks_"):
        return (t, v) if key.endswith("_vertex") else (t, f)
    return None
