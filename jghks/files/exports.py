"""Signatures in the files that viewers and peer libraries read.

- :func:`write_vtu`: VTK XML unstructured grid (ParaView, pyvista, meshio) through meshio: point
  arrays ``hks_scaled`` and ``ghks_<inv>_vertex``, cell arrays ``ghks_<inv>_normalized``, each
  with one component per time scale, every time scale of the result. Each component is named by
  its time scale (``t=0.0123``, VTK's ``ComponentName<i>`` attributes, which meshio's writer
  leaves out and VTK's XML reader reads), so ParaView's component menu walks through t by name;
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
from .contents import complete, pick_times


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


def write_ply(result: dict, path: str | os.PathLike, n_times: int = 8, quality: str = "trace",
              quality_time: float | None = None) -> None:
    """ASCII PLY of a result: ``quality`` (one of :data:`QUALITY`) at the time scale nearest
    ``quality_time`` (default: the middle one) as the vertex ``quality`` and its colours (and,
    for a GHKS invariant, its per-face values as the face ``quality``), and ``hks_scaled_<i>``,
    ``ghks_<inv>_vertex_<i>`` per vertex and ``ghks_<inv>_normalized_<i>`` per face at
    ``n_times`` time scales spread in log t; the time scales are header comments ``t_<i>``."""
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
    where = "vertex" if quality == "hks" else "vertex and face"
    header = ["ply", "format ascii 1.0", "comment written by jghks",
              f"comment {where} quality = {_quality_key(quality)} at t = {grid[q_index]:.9g}"]
    header += [f"comment t_{i} = {ts[j]:.9g} (ghks_*), {hks_ts[j]:.9g} (hks_scaled)"
               for i, j in enumerate(idx)]
    header += [f"element vertex {len(verts)}", "property float x", "property float y",
               "property float z", "property uchar red", "property uchar green",
               "property uchar blue"]
    header += [f"property float {n}" for n, _ in vcols]
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    header += [f"property float {n}" for n, _ in fcols]
    header += ["end_header"]
    vdata = np.column_stack([verts, colours, *[c for _, c in vcols]])
    fdata = np.column_stack([np.full(len(faces), 3), faces, *[c for _, c in fcols]])
    vfmt = ["%.9g"] * 3 + ["%d"] * 3 + ["%.9g"] * len(vcols)
    ffmt = ["%d"] * 4 + ["%.9g"] * len(fcols)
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


def write_vtu(result: dict, path: str | os.PathLike) -> None:
    """VTK XML unstructured grid of a result (meshio's writer): every time scale of every
    signature, one component per t (point arrays (v, t), cell arrays (f, t)), each component
    named ``t=<value>`` (``hks_ts`` for ``hks_scaled``, ``ts`` for the GHKS)."""
    import meshio

    ts, hks_ts = _times(result)
    point_data = {"hks_scaled": _signature(result, "hks").T.astype(np.float32)}
    cell_data = {}
    names = {"hks_scaled": component_names(hks_ts)}
    if _has_ghks(result):
        for inv in GHKS_INVARIANTS:
            point_data[f"ghks_{inv}_vertex"] = _signature(result, inv).T.astype(np.float32)
            cell_data[f"ghks_{inv}_normalized"] = [
                _signature(result, inv, "face").T.astype(np.float32)]
            names[f"ghks_{inv}_vertex"] = names[f"ghks_{inv}_normalized"] = component_names(ts)
    mesh = meshio.Mesh(np.asarray(result["verts"], np.float64),
                       [("triangle", np.asarray(result["faces"]))], point_data=point_data,
                       cell_data=cell_data)
    tmp, commit, discard = atomic_path(path, suffix=".vtu", clean_stale=True)
    try:
        meshio.write(tmp, mesh, file_format="vtu", compression=None)
        _annotate(tmp, {"ts": ts, "hks_ts": hks_ts}, names)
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


def _annotate(path: str, field_data: dict[str, np.ndarray],
              components: dict[str, list[str]]) -> None:
    """What meshio's writer leaves out: the time scales as VTK field data (ParaView's "Field
    Data", pyvista's ``field_data``) and the name of each component of the arrays in
    ``components`` (``ComponentName<i>`` attributes of their ``DataArray``, which VTK's XML
    reader turns into the array's component names: ParaView's component menu)."""
    with open(path, encoding="ascii") as fh:
        text = fh.read()
    block = "".join(
        f'<DataArray type="Float64" Name="{name}" NumberOfTuples="{len(a)}" format="ascii">'
        + " ".join(f"{x:.17g}" for x in np.asarray(a, np.float64)) + "</DataArray>"
        for name, a in field_data.items())
    text = text.replace("<UnstructuredGrid>", f"<UnstructuredGrid><FieldData>{block}</FieldData>",
                        1)
    for name, labels in components.items():
        attrs = "".join(f' ComponentName{i}="{label}"' for i, label in enumerate(labels))
        tag = f'<DataArray type="Float32" Name="{name}"'
        if text.count(tag) != 1:
            raise RuntimeError(f"meshio's VTU has {text.count(tag)} arrays {name!r}, expected 1")
        text = text.replace(tag, tag + attrs, 1)
    with open(path, "w", encoding="ascii") as fh:
        fh.write(text)
