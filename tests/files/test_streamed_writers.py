"""The files are streamed. The .npz: each array is cast to the file's float type and written in
turn (one float32 copy at a time, where np.savez of the compacted dict held them all). The VTU
is streamed (raw appended data written a block of rows at a time): writing it holds
no copy of the whole data, which the meshio writer did (base64 text of every array, then the
file read back whole as text and rewritten to name the components: 1.3 to 2.6 times the
arrays at once: 2.85 times on the first test's arrays, against 0.31 times now with the default
blocks; about 14 GB for a 1M-vertex mesh at 100 time scales)."""

from __future__ import annotations

import tracemalloc

import meshio
import numpy as np

from jghks.files import contents, exports
from jghks.options import GHKS_INVARIANTS


def _stored_result(v: int, f: int, t: int) -> dict:
    """A file's arrays with every key a VTU holds already stored (float32), so the writer
    derives nothing: what it allocates is its own."""
    rng = np.random.default_rng(0)
    out = {"verts": rng.standard_normal((v, 3)), "faces": rng.integers(0, v, (f, 3)),
           "ts": np.geomspace(1e-3, 1.0, t), "hks_ts": np.geomspace(2e-3, 2.0, t),
           "hks_scaled": rng.random((t, v), np.float32)}
    for inv in GHKS_INVARIANTS:
        out[f"ghks_{inv}_vertex"] = rng.random((t, v), np.float32)
        out[f"ghks_{inv}_normalized"] = rng.random((t, f), np.float32)
    return out


def test_the_vtu_is_written_in_blocks_and_reads_back(tmp_path):
    v, f, t = 20000, 40000, 30
    res = _stored_result(v, f, t)
    data = sum(x.nbytes for k, x in res.items() if k.startswith(("hks_scaled", "ghks_")))
    path = tmp_path / "r.vtu"
    exports.write_vtu(_stored_result(10, 12, 2), path)  # first-use imports are not the writer's
    tracemalloc.start()
    try:
        exports.write_vtu(res, path, rows=4096)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 0.1 * data, (peak / 2**20, data / 2**20)
    m = meshio.read(path)  # the raw appended layout, read by another implementation
    np.testing.assert_array_equal(m.points, res["verts"])
    np.testing.assert_array_equal(m.cells_dict["triangle"], res["faces"])
    np.testing.assert_array_equal(m.point_data["hks_scaled"], res["hks_scaled"].T)
    for inv in GHKS_INVARIANTS:
        np.testing.assert_array_equal(m.point_data[f"ghks_{inv}_vertex"],
                                      res[f"ghks_{inv}_vertex"].T)
        np.testing.assert_array_equal(m.cell_data[f"ghks_{inv}_normalized"][0],
                                      res[f"ghks_{inv}_normalized"].T)
    np.testing.assert_array_equal(m.field_data["ts"], res["ts"])


def test_blocks_of_any_size_give_the_same_file(tmp_path):
    res = _stored_result(300, 500, 4)
    files = []
    for rows in (1, 7, 300, 1 << 16):
        exports.write_vtu(res, tmp_path / f"r{rows}.vtu", rows=rows)
        files.append((tmp_path / f"r{rows}.vtu").read_bytes())
    assert all(b == files[0] for b in files[1:])


def test_the_npz_casts_and_writes_one_array_at_a_time(tmp_path):
    """Nine float64 arrays written as float32: the traced peak is that of one array (its cast,
    and the bytes the zip member is written from: 2.5 times its float32 copy), where
    np.savez(**compact(...)) held every copy at once (5.5 times the largest for five arrays,
    growing with their number)."""
    rng = np.random.default_rng(1)
    res = {f"ghks_{inv}_{kind}": rng.random((30, 40000 if kind == "normalized" else 20000))
           for inv in GHKS_INVARIANTS for kind in ("normalized", "vertex")}
    res["hks_scaled"] = rng.random((30, 20000))
    keys = list(res)
    largest = max(x.nbytes // 2 for x in res.values())  # the largest float32 copy
    path = tmp_path / "r.npz"
    contents.write_npz(tmp_path / "warm.npz", contents.compact_items(res, keys[:1]))
    tracemalloc.start()
    try:
        contents.write_npz(path, contents.compact_items(res, keys))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 3.0 * largest, (peak / 2**20, largest / 2**20)
    with np.load(path) as back:
        assert sorted(back.files) == sorted(keys)
        for key in keys:
            assert back[key].dtype == np.float32
            np.testing.assert_array_equal(back[key], res[key].astype(np.float32))
