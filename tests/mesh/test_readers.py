"""The readers refuse what they cannot read as written: malformed files, polygons in PLY,
coordinates beyond the float range, truncated STL, meshes without degrees of freedom."""

from __future__ import annotations
import re
import numpy as np
from helpers import run_cli
import jghks


def test_ply_polygons_are_reported_like_obj_and_off(tmp_path):
    """Item 12: PLY polygons were triangulated silently (OBJ and OFF reported it)."""
    import pytest
    import trimesh

    text = ("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
            "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
            "end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0.5 0\n4 0 1 2 3\n3 1 4 2\n")
    ascii_ply = tmp_path / "quad.ply"
    ascii_ply.write_text(text)
    binary_ply = tmp_path / "quad_binary.ply"
    trimesh.load(ascii_ply, process=False, force="mesh").export(binary_ply, encoding="binary")
    for path, n in ((ascii_ply, 1), (binary_ply, 0)):  # the binary copy holds triangles only
        with pytest.warns(jghks.RepairWarning, match="triangulated 1 polygon") if n else \
                __import__("contextlib").nullcontext():
            mesh = jghks.load_mesh(path)
        assert mesh.n_faces == 3 and len(mesh.repairs) == n
    res = run_cli("check", ascii_ply)
    assert "1 polygons in the file, triangulated" in res.stdout


def _grid_text(n=6):
    from jghks.mesh import shapes

    m = shapes.square(n)
    return m, [f"{x} {y} {z}" for x, y, z in m.verts], [f"{a} {b} {c}" for a, b, c in m.faces]


def test_malformed_files_are_refused_not_read_as_another_mesh(tmp_path):
    """Item 4: a 0-based OBJ passed `check` as "usable with --repair" and --repair computed a
    scrambled surface; an OFF shorter than its header was read as a different surface; a
    truncated ASCII PLY computed on the part that was read; OBJ relative indices between
    vertex lines resolved against the final vertex count. Each is now one clear error, from
    `check` and `load_mesh` alike; the intact files still read."""
    import pytest

    m, vlines, flines = _grid_text()
    nv, nf = len(vlines), len(flines)
    one_based = [" ".join(str(int(t) + 1) for t in f.split()) for f in flines]
    files = {
        "zero_based.obj": ("".join(f"v {v}\n" for v in vlines)
                           + "".join(f"f {f}\n" for f in flines), "counts vertices from 1"),
        "short.off": (f"OFF\n{nv} {nf} 0\n" + "".join(f"{v}\n" for v in vlines)
                      + "".join(f"3 {f}\n" for f in flines[:-2]), "truncated"),
        "short.ply": ("ply\nformat ascii 1.0\n"
                      f"element vertex {nv}\nproperty float x\nproperty float y\n"
                      f"property float z\nelement face {nf}\n"
                      "property list uchar int vertex_indices\nend_header\n"
                      + "".join(f"{v}\n" for v in vlines)
                      + "".join(f"3 {f}\n" for f in flines[: nf // 4]), "truncated"),
        "interleaved.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 1 1 0\nf -3 -1 -2\n",
                            "relative .negative. face indices"),
    }
    for fname, (text, message) in files.items():
        path = tmp_path / fname
        path.write_text(text)
        with pytest.raises(ValueError, match=message):
            jghks.load_mesh(path)
        res = run_cli("check", path)
        assert res.returncode == 2 and re.search(message, res.stderr), (fname, res.stderr)
        res = run_cli("compute", path, "--repair", "-k", "5", "--times", "3",
                      "-o", tmp_path / "o.npz")
        assert res.returncode == 2 and re.search(message, res.stderr), (fname, res.stderr)
    good = tmp_path / "good.obj"
    good.write_text("".join(f"v {v}\n" for v in vlines) + "".join(f"f {f}\n" for f in one_based))
    assert jghks.load_mesh(good).n_faces == nf
    whole = tmp_path / "whole.off"
    whole.write_text(f"OFF\n{nv} {nf} 0\n" + "".join(f"{v}\n" for v in vlines)
                     + "".join(f"3 {f}\n" for f in flines))
    np.testing.assert_array_equal(jghks.load_mesh(whole).faces, m.faces)


def test_coordinates_out_of_the_float_range_are_named():
    """Item 11: 1e+-200 coordinates said "zero area" (the squares under- or overflow)."""
    import pytest

    from jghks.mesh import shapes

    base = shapes.square(4)
    for scale in (1e200, 1e-200):
        with pytest.raises(ValueError, match="rescale the mesh"):
            jghks.Mesh.from_arrays(base.verts * scale, base.faces)
    for scale in (1e-60, 1e60):  # far, but representable: still read
        assert jghks.Mesh.from_arrays(base.verts * scale, base.faces).n_faces == base.n_faces


def test_a_truncated_stl_and_a_mesh_without_degrees_of_freedom_are_named(tmp_path):
    """Item 11, the rest: a truncated binary STL said "not a text file" (0.2: "No module named
    'charset_normalizer'"); a single triangle with bc0='dirichlet' said "use k <= 0"."""
    import pytest
    import trimesh

    whole = tmp_path / "whole.stl"
    trimesh.creation.icosphere(1).export(whole)
    data = whole.read_bytes()
    for cut in (len(data) // 2, len(data) - 7, 84):
        (tmp_path / "cut.stl").write_bytes(data[:cut])
        res = run_cli("check", tmp_path / "cut.stl")
        assert res.returncode == 2 and "binary STL" in res.stderr and "truncated" in res.stderr
    assert jghks.load_mesh(whole).n_faces == 80
    tri = jghks.Mesh.from_arrays(np.eye(3), np.array([[0, 1, 2]]))
    for kw, message in (({"bc0": "dirichlet"}, "every vertex is on the boundary"),
                        ({"bc1": "relative"}, "every edge is on the boundary")):
        with pytest.raises(ValueError, match=message) as err:
            jghks.compute_signatures(tri, k=1, n_times=2, **kw)
        assert "k <= 0" not in str(err.value)
