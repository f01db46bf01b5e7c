"""A fuzz test of the mesh readers (OBJ, OFF, PLY, STL).

Hypothesis writes small meshes as text, damages them (lines dropped, repeated, cut short,
tokens replaced by garbage such as ``nan``, ``-1``, ``1e999`` or a 20-digit index, stray bytes)
or writes random bytes under a format's name. Every input must be read correctly (an undamaged
file gives back the mesh that was written), refused with a one-line ValueError, or repaired;
`jghks check` must never exit 3 (an internal error); nothing may hang (a 20 s alarm per input).

Marked ``fuzz``: the suite runs a short, fixed set of 40 examples (``derandomize``);
``JGHKS_FULL_FUZZ=1`` runs 2000 drawn afresh, ``JGHKS_FUZZ_EXAMPLES=N`` any other number (drawn
afresh).
"""

from __future__ import annotations

import os
import signal
import warnings
from contextlib import contextmanager

import numpy as np
import pytest
from helpers import FULL_FUZZ, fuzz_size, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import jghks
from jghks.mesh import shapes

EXAMPLES = fuzz_size(40, 2000, "JGHKS_FUZZ_EXAMPLES")
FRESH = FULL_FUZZ or bool(os.environ.get("JGHKS_FUZZ_EXAMPLES"))  # else the fixed short set
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=not FRESH,
                database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
MESHES = {"ico": shapes.icosphere(0), "square": shapes.square(2), "torus": shapes.torus(5, 3)}
GARBAGE = ["nan", "inf", "-inf", "1e999", "-1", "0", "99999999999999999999", "abc", "", "1/2/3",
           "-0", "3.5", "1e-320", "\x00", "\u00e9", "#", "0x10", "+1", "1,2", "-99999"]


def serialize(fmt: str, mesh: jghks.Mesh) -> str:
    verts = [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.verts]
    if fmt == "obj":
        return ("".join(f"v {v}\n" for v in verts)
                + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in mesh.faces))
    body = "".join(f"{v}\n" for v in verts) + "".join(f"3 {a} {b} {c}\n" for a, b, c in mesh.faces)
    if fmt == "off":
        return f"OFF\n{mesh.n_verts} {mesh.n_faces} 0\n" + body
    return ("ply\nformat ascii 1.0\n"
            f"element vertex {mesh.n_verts}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {mesh.n_faces}\n"
            "property list uchar int vertex_indices\nend_header\n" + body)


def damage(text: str, edits) -> str:
    """Apply ``edits``: (operation, where in [0, 1), what in [0, 1), garbage) tuples."""
    lines = text.split("\n")
    for op, where, what, junk in edits:
        i = int(where * len(lines))
        if op == "drop":
            del lines[i]
        elif op == "repeat":
            lines.insert(i, lines[int(what * len(lines))])
        elif op in ("token", "remove", "append"):
            tokens = lines[i].split(" ")
            j = int(what * len(tokens))
            if op == "token":
                tokens[j] = junk
            elif op == "remove":
                del tokens[j]
            else:
                tokens.append(junk)
            lines[i] = " ".join(tokens)
        else:  # "cut" the file short, or a stray "byte"
            flat = "\n".join(lines)
            j = int(where * (len(flat) + 1))
            flat = flat[:j] if op == "cut" else flat[:j] + chr(int(what * 256)) + flat[j:]
            lines = flat.split("\n")
        lines = lines or [""]
    return "\n".join(lines)


EDIT = st.tuples(st.sampled_from(["drop", "repeat", "token", "remove", "append", "cut", "byte"]),
                 st.floats(0, 1, exclude_max=True), st.floats(0, 1, exclude_max=True),
                 st.sampled_from(GARBAGE))


class _Hang(Exception):
    pass


@contextmanager
def _alarm(seconds: int):
    def ring(*_):
        raise _Hang(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, ring)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _read(path, repair: bool):
    """The mesh, or the refusal's message (which must be one line)."""
    try:
        with _alarm(20), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh = jghks.load_mesh(path, repair=repair)
    except ValueError as exc:
        message = str(exc).strip()
        assert message and "\n" not in message, f"a refusal of more than one line: {message!r}"
        return message
    assert mesh.n_faces > 0 and np.all(np.isfinite(mesh.verts))
    assert mesh.faces.min() >= 0 and mesh.faces.max() < mesh.n_verts
    return mesh


def _check_exit(path) -> int:
    with _alarm(20):
        res = run_cli("check", path)
    assert res.returncode in (0, 1, 2), (res.returncode, res.stderr)
    return res.returncode


@pytest.mark.fuzz
@pytest.mark.skipif(not hasattr(signal, "SIGALRM"), reason="needs SIGALRM")
@FUZZ
@given(fmt=st.sampled_from(["obj", "off", "ply"]), shape=st.sampled_from(sorted(MESHES)),
       edits=st.lists(EDIT, max_size=3))
def test_damaged_text_files_are_read_refused_or_repaired(tmp_path, fmt, shape, edits):
    mesh = MESHES[shape]
    path = tmp_path / f"fuzz.{fmt}"
    path.write_bytes(damage(serialize(fmt, mesh), edits).encode("utf-8", "surrogateescape"))
    plain, repaired = _read(path, False), _read(path, True)
    code = _check_exit(path)
    if not edits:  # undamaged: read exactly as written
        assert isinstance(plain, jghks.Mesh), plain
        np.testing.assert_array_equal(plain.faces, mesh.faces)
        np.testing.assert_allclose(plain.verts, mesh.verts, rtol=1e-6, atol=1e-7)
        assert code == 0
    if isinstance(plain, jghks.Mesh):
        assert code == 0 and isinstance(repaired, jghks.Mesh)


@pytest.mark.fuzz
@pytest.mark.skipif(not hasattr(signal, "SIGALRM"), reason="needs SIGALRM")
@FUZZ
@given(fmt=st.sampled_from(["obj", "off", "ply", "stl"]),
       head=st.sampled_from([b"", b"OFF\n", b"ply\nformat ascii 1.0\n", b"v 0 0 0\n", b"solid x\n",
                             b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n"]),
       body=st.binary(max_size=600))
def test_random_bytes_are_refused_in_one_line_never_an_internal_error(tmp_path, fmt, head, body):
    path = tmp_path / f"bytes.{fmt}"
    path.write_bytes(head + body)
    _read(path, False)
    _read(path, True)
    _check_exit(path)


def test_a_corner_count_beyond_int64_is_refused_not_an_overflow(tmp_path):
    """Found by the fuzzing above: an OFF face line whose corner count does not fit in 64 bits
    raised OverflowError (exit 3) while the polygons were counted."""
    mesh = MESHES["ico"]
    text = serialize("off", mesh).replace("\n3 0 ", "\n99999999999999999999 0 ", 1)
    path = tmp_path / "huge.off"
    path.write_text(text)
    _read(path, False)
    _read(path, True)
    _check_exit(path)


def test_headers_that_promise_more_than_the_file_holds_say_truncated(tmp_path):
    """A binary PLY or an OFF file whose header declares 10^12 vertices said trimesh's "PLY is
    unexpected length" and "cannot reshape array of size 3 into shape (1000000000000,3)"."""
    files = {
        "big.ply": (b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n"
                    b"property float x\nproperty float y\nproperty float z\nelement face 1\n"
                    b"property list uchar int vertex_indices\nend_header\n" + bytes(16)),
        "big.off": b"OFF\n1000000000000 1000000000000 0\n0 0 0\n",
    }
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
        message = _read(tmp_path / name, False)
        assert "header declares 1000000000000 vertices" in message and "truncated" in message
        assert _check_exit(tmp_path / name) == 2
