"""Issue 27, items 7, 8, 11 and 13 (readers): no file is read as something it is not."""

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
