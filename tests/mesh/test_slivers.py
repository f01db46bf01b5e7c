"""A sliver that `check` called usable broke the solve. A 20 x 20 grid with
one vertex lifted 1e-12 above the midpoint of a neighbouring edge: the face between them has
twice its area ~2e-11 of its longest edge squared (above the zero-area bound, 1e-12), its
cotangents ~1e10, and the pencil is too ill-conditioned for inertia counts (`compute -k 20`
exited 3 with a false cluster and advice, solver='dense', that the command line cannot follow).
Now such faces are refused by the loader and `check`, and ``--repair`` flips them away."""

from __future__ import annotations

import numpy as np
import pytest

import jghks
from jghks.cli.messages import cli_words
from jghks.mesh import geometry
from jghks.mesh.shapes import square

from helpers import run_cli


def _sliver():
    grid = square(20)
    verts, faces = np.array(grid.verts), np.array(grid.faces)
    v = 8 * 20 + 8  # an interior vertex
    face = faces[np.flatnonzero((faces == v).any(axis=1))[0]]
    a, b = [int(x) for x in face if x != v]
    verts[v] = 0.5 * (verts[a] + verts[b]) + [0.0, 0.0, 1e-12]
    return verts, faces


def _obj(path, verts, faces):
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in verts.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def test_check_reports_the_sliver_and_repair_flips_it():
    verts, faces = _sliver()
    report = jghks.check_mesh((verts, faces))
    assert not report.ok and report.near_degenerate_faces >= 1
    assert "near-degenerate" in str(report) and report.repairable
    assert any("flipped" in r for r in report.repairs)
    with pytest.raises(ValueError, match="near-degenerate.*repair=True"):
        jghks.Mesh.from_arrays(verts, faces)
    mesh = jghks.repair_arrays(verts, faces, report=lambda msg: None)
    assert mesh.n_verts == len(verts) and mesh.n_faces == len(faces)
    assert mesh.n_boundary_loops == 1 and mesh.betti1 == 0  # the same surface
    assert not geometry.near_degenerate_faces(mesh.verts, mesh.faces).any()
    result = jghks.compute_signatures(mesh, k=20, n_times=4)
    assert np.all(np.isfinite(result["evals0"])) and np.all(np.isfinite(result["evals1"]))


def test_cli_check_and_compute(tmp_path):
    path = tmp_path / "sliver.obj"
    _obj(path, *_sliver())
    check = run_cli("check", path)
    assert check.returncode == 1 and "near-degenerate" in check.stdout, check.stdout
    refused = run_cli("compute", path, "-k", "20", "--times", "4", "-o", tmp_path / "r.npz")
    assert refused.returncode == 2, refused.stderr
    assert "near-degenerate" in refused.stderr and "--repair" in refused.stderr
    assert "repair=True" not in refused.stderr and "solver=" not in refused.stderr
    done = run_cli("compute", path, "-k", "20", "--times", "4", "--repair", "-o",
                   tmp_path / "r.npz")
    assert done.returncode == 0, done.stderr
    assert "repair: flipped" in done.stderr


def test_a_sliver_that_no_flip_fixes_is_refused_with_what_to_do():
    """A needle (two corners nearly coincident): no flip of its longest edge helps."""
    verts, faces = np.array(square(3).verts), np.array(square(3).faces)
    verts[4] = verts[1] + [0.0, 1e-11, 0.0]  # the centre just above a boundary midpoint
    with pytest.raises(ValueError, match="near-degenerate"):
        jghks.repair_arrays(verts, faces, report=lambda msg: None)


def _raised_messages(package: str) -> list[str]:
    """The text of every SolverError (what the CLI shows as a solver error) raised in ``package``'s modules, adjacent literals joined and
    each formatted value shown as X."""
    import ast
    from pathlib import Path

    root = Path(jghks.__file__).parent / package
    out = []
    for path in root.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call) and node.exc.args
                    and getattr(node.exc.func, "id", "") == "SolverError"):
                arg = node.exc.args[0]
                parts = [arg] if not isinstance(arg, ast.BinOp) else [arg.left, arg.right]
                text = ""
                for part in parts:
                    for piece in getattr(part, "values", [part]):
                        text += piece.value if isinstance(piece, ast.Constant) and isinstance(
                            piece.value, str) else "X"
                out.append(text)
    return out


def test_solver_advice_is_in_the_command_line_s_words():
    """What the CLI shows of the solvers' errors names nothing it has no option for."""
    messages = [m for m in _raised_messages("spectra") if "solver=" in m]
    assert len(messages) >= 4
    for message in messages:
        text = cli_words(" ".join(message.split()))
        assert "solver=" not in text and "method=" not in text, text
