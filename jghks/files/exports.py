"""Signatures in the files that viewers and peer libraries read.

- :func:`write_vtu`: VTK XML unstructured grid (ParaView, pyvista, meshio), raw appended binary
  data streamed to the file: point arrays ``hks_scaled`` and ``ghks_<inv>_vertex``, cell arrays
  ``ghks_<inv>_normalized``, each with one component per time scale, every time scale of the
  result. Each component is named by its time scale (``t=0.0123``, VTK's ``ComponentName<i>``
  attributes, which VTK's XML reader reads), so ParaView's component menu walks through t by name;
  the time scales are also field data ``ts`` / ``hks_ts``. One array per signature, not one
  per time scale: the same bytes, and a menu of 9 arrays instead of 900 at the default 100 t.
- :func:`write_ply`: ASCII PLY of what each PLY reader can take. What the readers expose
  (trimesh 5.2, pyvista 0.49 / VTK 9.7, pymeshlab 2025.7, plyfile 1.1, meshio 5.3):

  ============ ================================================================================
  plyfile      every property, by name (ASCII and binary)
  meshio       every vertex property as ``point_data``, every face one as ``cell_data``, by
               name; binary PLY with face properties fails ("buffer size must be a multiple of
               element size"), hence ASCII
  trimesh      colours (``visual.vertex_colors``); every property by name only in
               ``metadata["_ply_raw"][element]["data"]``: its loader keeps no custom property
               in ``vertex_attributes``, even from its own exporter
  pyvista      VTK's PLY reader: colours (``RGB``), normals, texture coordinates, face
               ``intensity`` only, no other property under any name or type;
               ``pyvista.read_meshio`` (meshio's reader) gives every property by name
  pymeshlab    vertex and face ``quality`` (``vertex_scalar_array``, ``face_scalar_array``) and
               colours; no custom attribute (float or double) is loaded from a PLY
  ============ ================================================================================

  So no PLY layout gives every reader named properties: the file has one chosen signature at
  one time scale as vertex ``quality`` and its ``red green blue`` colours (what all five show),
  the per-face values of that signature as face ``quality`` (GHKS only), and every signature at
  ``n_times`` time scales under the names of the result's keys: vertex ``hks_scaled_<i>``,
  ``ghks_<inv>_vertex_<i>``, face ``ghks_<inv>_normalized_<i>``, with ``t_<i>`` in the header
  comments (plyfile, meshio, ``pyvista.read_meshio``, trimesh's ``_ply_raw``). The VTU is the
  file for named arrays in ParaView / pyvista.
"""

from __future__ import annotations

import os

import numpy as np

from ..options import GHKS_INVARIANTS, QUALITY
from .atomic import atomic_path
from .contents import complete, pick_times, to_float


def _signature(result: dict, name: str, where: str = "vertex") -> np.ndarray:
    if name == "hks":
        return np.asarray(complete(result, ["hks_scaled"])["hks_scaled"])
    key = f"ghks_{name}_{'vertex' if where == 'vertex' else 'normalized'}"
    return np.asarray(complete(result, [key])[key])


def _has_ghks(result: dict) -> bool:
    return "ghks_smaller_normalized" in result or "ghks_trace_normalized" in result


def _times(result: dict) -> tuple[np.ndarray, np.ndarray]:
    hks_ts = np.asarray(result.get("hks_ts", result.get("ts")))
    return np.asarray(result.get("ts", hks_ts)), hks_ts


def check_range(result: dict, dtype=np.float32) -> None:
    """ValueError unless every array a VTU or PLY of ``result`` holds fits ``dtype``
    (:func:`jghks.files.contents.to_float`): what `jghks compute` checks before writing any
    file, so that a refused export leaves no .npz behind either."""
    to_float(result["verts"], dtype, "verts")
    for name in ("hks", *(GHKS_INVARIANTS if _has_ghks(result) else ())):
        to_float(_signature(result, name), dtype, _key(name))
        if name != "hks":
            to_float(_signature(result, name, "face"), dtype, _key(name, "face"))


def _key(name: str, where: str = "vertex") -> str:
    """The result key of a signature (``hks`` or a GHKS invariant) per vertex or face."""
    if name == "hks":
        return "hks_scaled"
    return f"ghks_{name}_{'vertex' if where == 'vertex' else 'normalized'}"


def write_ply(result: dict, path: str | os.PathLike, n_times: int = 8, quality: str = "trace",
              quality_time: float | None = None, dtype=np.float32) -> None:
    """ASCII PLY of a result: ``quality`` (one of :data:`QUALITY`) at the time scale nearest
    ``quality_time`` (default: the middle one) as the vertex ``quality`` and its colours (and,
    for a GHKS invariant, its per-face values as the face ``quality``), and ``hks_scaled_<i>``,
    ``ghks_<inv>_vertex_<i>`` per vertex and ``ghks_<inv>_normalized_<i>`` per face at
    ``n_times`` time scales spread in log t; the time scales are header comments ``t_<i>``.
    Coordinates and values are PLY ``float`` (``dtype`` float32, refused with a ValueError
    where they do not fit it) or ``double`` (``dtype`` float64)."""
    if quality not in QUALITY:
        raise ValueError(f"quality must be one of {QUALITY}, got {quality!r}")
    ghks = _has_ghks(result)
    if quality != "hks" and not ghks:
        raise ValueError(f"quality {quality!r} needs the GHKS (an --hks-only result has the "
                         "HKS alone: use quality 'hks')")
    verts, faces = np.asarray(result["verts"]), np.asarray(result["faces"])
    ts, hks_ts = _times(result)
    idx = pick_times(ts, n_times)
    grid = hks_ts if quality == "hks" else ts
    q_index = (len(grid) // 2 if quality_time is None
               else int(np.argmin(np.abs(np.log(grid) - np.log(quality_time)))))
    q = _signature(result, quality)[q_index]
    colours = _colours(q)
    vcols = [("quality", q)] + [(f"hks_scaled_{i}", v)
                                for i, v in enumerate(_signature(result, "hks")[idx])]
    fcols = [] if quality == "hks" else [("quality", _signature(result, quality, "face")[q_index])]
    for inv in GHKS_INVARIANTS if ghks else ():
        vcols += [(f"ghks_{inv}_vertex_{i}", v) for i, v in enumerate(_signature(result, inv)[idx])]
        fcols += [(f"ghks_{inv}_normalized_{i}", v)
                  for i, v in enumerate(_signature(result, inv, "face")[idx])]
    double = np.dtype(dtype) == np.float64
    verts = to_float(verts, dtype, "verts")
    where_key = {"quality": _key(quality)}
    vcols = [(n, to_float(c, dtype, where_key.get(n, n.rsplit("_", 1)[0]))) for n, c in vcols]
    where_key = {"quality": _key(quality, "face")}
    fcols = [(n, to_float(c, dtype, where_key.get(n, n.rsplit("_", 1)[0]))) for n, c in fcols]
    ptype, pfmt = ("double", "%.17g") if double else ("float", "%.9g")
    where = "vertex" if quality == "hks" else "vertex and face"
    header = ["ply", "format ascii 1.0", "comment written by jghks",
              f"comment {where} quality = {_quality_key(quality)} at t = {grid[q_index]:.9g}"]
    header += [f"comment t_{i} = {ts[j]:.9g} (ghks_*), {hks_ts[j]:.9g} (hks_scaled)"
               for i, j in enumerate(idx)]
    header += [f"element vertex {len(verts)}", f"property {ptype} x", f"property {ptype} y",
               f"property {ptype} z", "property uchar red", "property uchar green",
               "property uchar blue"]
    header += [f"property {ptype} {n}" for n, _ in vcols]
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    header += [f"property {ptype} {n}" for n, _ in fcols]
    header += ["end_header"]
    as64 = lambda c: np.asarray(c, np.float64)  # noqa: E731 - column_stack: one dtype
    vdata = np.column_stack([as64(verts), colours, *[as64(c) for _, c in vcols]])
    fdata = np.column_stack([np.full(len(faces), 3), faces, *[as64(c) for _, c in fcols]])
    vfmt = [pfmt] * 3 + ["%d"] * 3 + [pfmt] * len(vcols)
    ffmt = ["%d"] * 4 + [pfmt] * len(fcols)
    tmp, commit, discard = atomic_path(path, suffix=".ply", clean_stale=True)
    try:
        with open(tmp, "w", encoding="ascii") as fh:
            fh.write("\n".join(header) + "\n")
            np.savetxt(fh, vdata, fmt=vfmt)
            np.savetxt(fh, fdata, fmt=ffmt)
        commit()
    finally:
        discard()


def _quality_key(quality: str) -> str:
    """The result keys the PLY's ``quality`` holds (vertex, face) for a :data:`QUALITY`."""
    if quality == "hks":
        return "hks_scaled"
    return f"ghks_{quality}_vertex (vertex), ghks_{quality}_normalized (face)"


def _colours(values: np.ndarray) -> np.ndarray:
    """(v, 3) uchar colours of ``values`` (1st to 99th percentile, the figures' colour map)."""
    import matplotlib

    lo, hi = np.percentile(values, [1, 99])
    scaled = np.clip((values - lo) / (hi - lo if hi > lo else 1.0), 0.0, 1.0)
    return np.round(matplotlib.colormaps["RdYlBu_r"](scaled)[:, :3] * 255).astype(np.uint8)


def write_vtu(result: dict, path: str | os.PathLike, dtype=np.float32,
              rows: int = 1 << 16) -> None:
    """VTK XML unstructured grid of a result: every time scale of every signature, one
    component per t (point arrays (v, t), cell arrays (f, t)), each component named
    ``t=<value>`` (``hks_ts`` for ``hks_scaled``, ``ts`` for the GHKS), the time scales as
    field data. The arrays are ``dtype`` (float32, refused with a ValueError where the values
    do not fit it, or float64); the coordinates float64.

    Written as raw appended binary data (VTK's own layout, read by VTK, ParaView, pyvista and
    meshio), streamed: one signature is made at a time and goes to the file ``rows`` rows at
    a time, so the writer holds no copy of the whole data (a base64 or XML text of it was
    1.3 to 2.6 times the arrays' size)."""
    ts, hks_ts = _times(result)
    verts = np.asarray(result["verts"], np.float64)
    faces = np.asarray(result["faces"])
    v, f = len(verts), len(faces)
    kind = "Float64" if np.dtype(dtype) == np.float64 else "Float32"
    # (array name: the result key, signature, per vertex or face, its time scales)
    point = [(_key("hks"), "hks", "vertex", hks_ts)]
    cell = []
    if _has_ghks(result):
        for inv in GHKS_INVARIANTS:
            point.append((_key(inv), inv, "vertex", ts))
            cell.append((_key(inv, "face"), inv, "face", ts))
    sizes = {"Points": v * 3 * 8, "connectivity": f * 3 * 8, "offsets": f * 8, "types": f}
    width = np.dtype(dtype).itemsize
    for name, _, where, times in point + cell:
        sizes[name] = (v if where == "vertex" else f) * len(times) * width
    offsets, at = {}, 0
    for name, size in sizes.items():
        offsets[name] = at
        at += 8 + size  # each block: its UInt64 byte count, then its bytes

    def tag(name, vtk_type, comps=1, labels=None, with_name=True):
        attrs = "".join(f' ComponentName{i}="{label}"' for i, label in enumerate(labels or ()))
        named = f' Name="{name}"' if with_name else ""
        return (f'<DataArray type="{vtk_type}"{named} NumberOfComponents="{comps}"{attrs} '
                f'format="appended" offset="{offsets[name]}"/>\n')

    field = "".join(
        f'<DataArray type="Float64" Name="{name}" NumberOfTuples="{len(a)}" format="ascii">'
        + " ".join(f"{x:.17g}" for x in np.asarray(a, np.float64)) + "</DataArray>\n"
        for name, a in (("ts", ts), ("hks_ts", hks_ts)))
    header = (
        '<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0" '
        'byte_order="LittleEndian" header_type="UInt64">\n<UnstructuredGrid>\n'
        f"<FieldData>\n{field}</FieldData>\n"
        f'<Piece NumberOfPoints="{v}" NumberOfCells="{f}">\n'
        f'<Points>\n{tag("Points", "Float64", 3, with_name=False)}</Points>\n'
        f'<Cells>\n{tag("connectivity", "Int64")}{tag("offsets", "Int64")}'
        f'{tag("types", "UInt8")}</Cells>\n'
        "<PointData>\n" + "".join(tag(n, kind, len(t), component_names(t))
                                  for n, _, _, t in point) + "</PointData>\n"
        "<CellData>\n" + "".join(tag(n, kind, len(t), component_names(t))
                                 for n, _, _, t in cell) + "</CellData>\n"
        '</Piece>\n</UnstructuredGrid>\n<AppendedData encoding="raw">\n_')
    out_type = np.dtype(dtype).newbyteorder("<")
    tmp, commit, discard = atomic_path(path, suffix=".vtu", clean_stale=True)
    try:
        with open(tmp, "wb") as fh:
            fh.write(header.encode("ascii"))

            def block(name, n, make):  # n rows, made ``rows`` at a time
                fh.write(np.array(sizes[name], "<u8").tobytes())
                for a in range(0, n, rows):
                    fh.write(np.ascontiguousarray(make(a, min(a + rows, n))).tobytes())

            block("Points", v, lambda a, b: verts[a:b].astype("<f8"))
            block("connectivity", f, lambda a, b: faces[a:b].astype("<i8"))
            block("offsets", f, lambda a, b: 3 * np.arange(a + 1, b + 1, dtype="<i8"))
            block("types", f, lambda a, b: np.full(b - a, 5, np.uint8))  # VTK_TRIANGLE
            for name, sig_name, where, _ in point + cell:
                values = to_float(_signature(result, sig_name, where), out_type, name)  # (t, n)
                block(name, values.shape[1], lambda a, b, x=values: x[:, a:b].T)
                del values
            fh.write(b"\n</AppendedData>\n</VTKFile>\n")
        commit()
    finally:
        discard()


def component_names(ts: np.ndarray) -> list[str]:
    """``t=<value>`` for each time scale, with the fewest significant digits (4 or more) that
    tell every two apart."""
    ts = np.asarray(ts, np.float64)
    for digits in range(4, 18):
        names = [f"t={t:.{digits}g}" for t in ts]
        if len(set(names)) == len(names):
            return names
    return [f"t={t!r}" for t in ts.tolist()]
