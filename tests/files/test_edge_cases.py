"""Readers and stores: no file is read as something it is not."""

from __future__ import annotations

import numpy as np
import pytest

import jghks
from jghks.cli.main import main
from jghks.mesh.shapes import icosphere


def _off(path, mesh):
    lines = ["OFF", f"{mesh.n_verts} {mesh.n_faces} 0"]
    lines += [f"{x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.verts]
    lines += [f"3 {a} {b} {c}" for a, b, c in mesh.faces]
    path.write_text("\n".join(lines) + "\n")


def _ply(path, mesh):
    lines = ["ply", "format ascii 1.0", f"element vertex {mesh.n_verts}", "property float x",
             "property float y", "property float z", f"element face {mesh.n_faces}",
             "property list uchar int vertex_indices", "end_header"]
    lines += [f"{x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.verts]
    lines += [f"3 {a} {b} {c}" for a, b, c in mesh.faces]
    path.write_text("\n".join(lines) + "\n")


def _obj(path, mesh, bom=False):
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.verts]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + ("\n".join(lines) + "\n").encode())


def _cut(path, n):
    data = path.read_bytes()
    path.write_bytes(data[:-n])


# ------------------------------------------------------------------ item 7: cut last line
@pytest.mark.parametrize("writer", [_off, _ply, _obj])
@pytest.mark.parametrize("cut", [3, 2])
def test_file_cut_inside_its_last_line_refused(tmp_path, writer, cut):
    mesh = icosphere(2)  # 162 vertices: indices of 3 digits
    path = tmp_path / f"t.{writer.__name__[1:]}"
    writer(path, mesh)
    _cut(path, cut)
    with pytest.raises(ValueError, match="cut|truncated"):
        jghks.load_mesh(path)
    with pytest.raises(ValueError, match="cut|truncated"):
        jghks.load_mesh(path, repair=True)
    with pytest.raises(ValueError, match="cut|truncated"):
        jghks.check_mesh(path)


def test_cli_check_and_compute_repair_refuse_a_cut_file(tmp_path, capsys):
    path = tmp_path / "t.ply"
    _ply(path, icosphere(2))
    _cut(path, 3)
    assert main(["check", str(path)]) == 2
    assert main(["compute", str(path), "--repair", "-k", "5", "-o", str(tmp_path / "o.npz")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and not (tmp_path / "o.npz").exists()


def test_whole_file_without_final_newline_after_a_word_still_reads(tmp_path):
    mesh = icosphere(1)
    path = tmp_path / "t.off"
    _off(path, mesh)
    path.write_bytes(path.read_bytes() + b"# end")  # a comment, no newline: not a cut number
    assert jghks.load_mesh(path).n_faces == mesh.n_faces


# ------------------------------------------------------------------ items 8 and 11: the store
@pytest.fixture(scope="module")
def store_with_failed(tmp_path_factory):
    d = tmp_path_factory.mktemp("store")
    _obj(d / "s.obj", icosphere(1))
    store = d / "store"
    assert jghks.run_batch([str(d / "s.obj")], str(store), k=5, n_times=4, workers=0,
                           progress=False).exit_status == 0
    # a second option set fails (k <= beta0): the entry file of the first is left
    jghks.run_batch([str(d / "s.obj")], str(store), k=1, n_times=4, workers=0, progress=False)
    return d, store


def test_load_signatures_refuses_entry_the_index_calls_failed(store_with_failed):
    _, store = store_with_failed
    assert jghks.list_signatures(store)["s"]["status"] == "failed"
    with pytest.raises(ValueError, match="failed"):
        jghks.load_signatures(store, "s")


@pytest.mark.parametrize("name", ["../../other/x", "../s", "/etc/passwd", "a/../../s", ""])
def test_load_signatures_stays_inside_the_store(store_with_failed, name):
    d, store = store_with_failed
    (d / "other").mkdir(exist_ok=True)
    np.savez(d / "other" / "x.npz", metadata=np.array("{}"))
    with pytest.raises(ValueError, match="name"):
        jghks.load_signatures(store, name)


def test_load_signatures_of_a_non_npz_entry(tmp_path):
    store = tmp_path / "store"
    (store / "entries").mkdir(parents=True)
    (store / "entries" / "x.npz").write_bytes(b"\x80\x04not a zip at all" * 10)
    with pytest.raises(ValueError) as info:
        jghks.load_signatures(store, "x")
    assert "pickle" not in str(info.value) and "npz" in str(info.value)


def test_run_batch_takes_one_path_as_one_input(tmp_path):
    from jghks.cli.batch import find_meshes

    _obj(tmp_path / "x.obj", icosphere(1))
    assert [n for n, _ in find_meshes(str(tmp_path / "x.obj"))] == ["x"]
    assert [n for n, _ in find_meshes(tmp_path / "x.obj")] == ["x"]


def test_symlinked_subfolder_warned(tmp_path):
    from jghks.cli.batch import find_meshes

    (tmp_path / "in").mkdir()
    (tmp_path / "real").mkdir()
    _obj(tmp_path / "in" / "a.obj", icosphere(1))
    _obj(tmp_path / "real" / "b.obj", icosphere(1))
    (tmp_path / "in" / "linked").symlink_to(tmp_path / "real", target_is_directory=True)
    with pytest.warns(UserWarning, match="linked"):
        names = [n for n, _ in find_meshes([tmp_path / "in"])]
    assert names == ["a"]


# ------------------------------------------------------------------ item 13: readers
def test_utf8_bom_keeps_the_first_vertex(tmp_path):
    mesh = icosphere(1)
    path = tmp_path / "bom.obj"
    _obj(path, mesh, bom=True)
    got = jghks.load_mesh(path)
    assert got.n_verts == mesh.n_verts
    np.testing.assert_allclose(got.verts, mesh.verts, atol=1e-6)


def test_face_index_beyond_the_vertices_in_words(tmp_path):
    path = tmp_path / "far.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n")
    with pytest.raises(ValueError) as info:
        jghks.load_mesh(path)
    msg = str(info.value)
    assert "vert" in msg and "index" in msg and "out of bounds for axis" not in msg


def test_faces_of_two_corners_refused(tmp_path):
    path = tmp_path / "two.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4\n")
    with pytest.raises(ValueError, match="fewer than 3"):
        jghks.load_mesh(path)
