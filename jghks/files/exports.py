"""Signatures in the files that viewers and peer libraries read (issue 17 item 1).

- :func:`write_vtu`: VTK XML unstructured grid (ParaView, pyvista, meshio) through meshio: point
  arrays ``hks_scaled`` and ``ghks_<inv>_vertex``, cell arrays ``ghks_<inv>_normalized``, each
  with one component per time scale (ParaView's component selector walks through t), and the
  time scales as field data ``ts`` / ``hks_ts``.
- :func:`write_ply`: ASCII PLY whose vertex ``quality`` is one chosen signature at one time
  scale, with ``red green blue`` colours of it (what MeshLab shows and its loader reads), plus
  every signature at 8 time scales as vertex and face properties (plyfile, meshio). ASCII
  because meshio's PLY reader fails on binary face properties ("buffer size must be a multiple
  of element size"); VTK's PLY reader keeps only positions and colours, hence the VTU.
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
    ``quality_time`` (default: the middle one) as the vertex ``quality`` and its colours, and
    ``hks_<i>``, ``ghks_<inv>_<i>`` (vertex averages) per vertex and ``ghks_<inv>_<i>`` per face
    at ``n_times`` time scales spread in log t; the time scales are header comments."""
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
    hks = _signature(result, "hks")
    vcols = [("quality", q)] + [(f"hks_{i}", hks[j]) for i, j in enumerate(idx)]
    fcols = []
    for inv in GHKS_INVARIANTS if ghks else ():
        vcols += [(f"ghks_{inv}_{i}", v) for i, v in enumerate(_signature(result, inv)[idx])]
        fcols += [(f"ghks_{inv}_{i}", v) for i, v in enumerate(_signature(result, inv, "face")[idx])]
    header = ["ply", "format ascii 1.0", "comment written by jghks",
              f"comment quality = {quality} at t = {grid[q_index]:.9g}"]
    header += [f"comment t_{i} = {ts[j]:.9g} (GHKS), {hks_ts[j]:.9g} (HKS)"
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


def _colours(values: np.ndarray) -> np.ndarray:
    """(v, 3) uchar colours of ``values`` (1st to 99th percentile, the figures' colour map)."""
    import matplotlib

    lo, hi = np.percentile(values, [1, 99])
    scaled = np.clip((values - lo) / (hi - lo if hi > lo else 1.0), 0.0, 1.0)
    return np.round(matplotlib.colormaps["RdYlBu_r"](scaled)[:, :3] * 255).astype(np.uint8)


def write_vtu(result: dict, path: str | os.PathLike) -> None:
    """VTK XML unstructured grid of a result (meshio's writer): every time scale of every
    signature, one component per t (point arrays (v, t), cell arrays (f, t))."""
    import meshio

    point_data = {"hks_scaled": _signature(result, "hks").T.astype(np.float32)}
    cell_data = {}
    if _has_ghks(result):
        for inv in GHKS_INVARIANTS:
            point_data[f"ghks_{inv}_vertex"] = _signature(result, inv).T.astype(np.float32)
            cell_data[f"ghks_{inv}_normalized"] = [
                _signature(result, inv, "face").T.astype(np.float32)]
    ts, hks_ts = _times(result)
    mesh = meshio.Mesh(np.asarray(result["verts"], np.float64),
                       [("triangle", np.asarray(result["faces"]))], point_data=point_data,
                       cell_data=cell_data)
    tmp, commit, discard = atomic_path(path, suffix=".vtu", clean_stale=True)
    try:
        meshio.write(tmp, mesh, file_format="vtu", compression=None)
        _add_field_data(tmp, {"ts": ts, "hks_ts": hks_ts})
        commit()
    finally:
        discard()


def _add_field_data(path: str, arrays: dict[str, np.ndarray]) -> None:
    """Put the time scales into the file as VTK field data (ParaView's "Field Data", pyvista's
    ``field_data``), which meshio's writer leaves out."""
    with open(path, encoding="ascii") as fh:
        text = fh.read()
    block = "".join(
        f'<DataArray type="Float64" Name="{name}" NumberOfTuples="{len(a)}" format="ascii">'
        + " ".join(f"{x:.17g}" for x in np.asarray(a, np.float64)) + "</DataArray>"
        for name, a in arrays.items())
    text = text.replace("<UnstructuredGrid>", f"<UnstructuredGrid><FieldData>{block}</FieldData>",
                        1)
    with open(path, "w", encoding="ascii") as fh:
        fh.write(text)
