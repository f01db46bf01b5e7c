"""One table of degenerate inputs over the public entry points.

Every case must give EITHER a finite result (no NaN or infinity, no negative eigenvalue, maps
in range) OR a clean refusal (a one-line ValueError in the library's words; exit 2 with one
`jghks:` line and no traceback on the command line). Nothing in between."""

from __future__ import annotations

import numpy as np
import pytest

import jghks
from jghks.cli.main import main
from jghks.mesh.shapes import icosphere, square

RAW_WORDS = ("broadcast", "operands could not", "pickle", "Traceback", "index out of bounds",
             "internal error")


def _sphere(scale=1.0, dtype=np.float64, sub=1):
    s = icosphere(sub)
    return jghks.Mesh.from_arrays((s.verts * scale).astype(dtype), s.faces, name="sphere")


def _spheres(n):
    s = icosphere(1)
    verts = np.concatenate([s.verts + [3.0 * i, 0, 0] for i in range(n)])
    return jghks.Mesh.from_arrays(verts, np.concatenate([s.faces + i * s.n_verts
                                                         for i in range(n)]), name="spheres")


def _triangle():
    return jghks.Mesh.from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], name="tri")


def _tetra():
    v = [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]
    return jghks.Mesh.from_arrays(v, [[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]], name="tetra")


def _scaled(scale):
    return lambda: _sphere(scale)


# (label, callable) pairs; each callable returns a result (dict / array) or raises
def _cases():
    cs = jghks.compute_signatures
    ch = jghks.compute_hks
    yield "sig k=1 (k = beta0)", lambda: cs(_sphere(), k=1, n_times=4)
    yield "sig k=2", lambda: cs(_sphere(), k=2, n_times=4)
    yield "sig k=n-2 (near n)", lambda: cs(_sphere(), k=40, n_times=4)
    yield "sig k=n", lambda: cs(_sphere(), k=42, n_times=4)
    yield "sig k=n+1", lambda: cs(_sphere(), k=43, n_times=4)
    yield "sig k=0", lambda: cs(_sphere(), k=0, n_times=4)
    yield "sig triangle k=1", lambda: cs(_triangle(), k=1, n_times=4)
    yield "sig triangle k=3", lambda: cs(_triangle(), k=3, n_times=4)
    yield "sig tetra k=4", lambda: cs(_tetra(), k=4, n_times=4)
    yield "sig torus k=2 (k <= beta1)", lambda: cs(jghks.mesh.shapes.torus(8, 6), k=2, n_times=4)
    yield "sig 3 spheres k=3 (k = beta0)", lambda: cs(_spheres(3), k=3, n_times=4)
    yield "sig 3 spheres k=5", lambda: cs(_spheres(3), k=5, n_times=4)
    yield "sig 3 spheres k=3 given ts", lambda: cs(_spheres(3), k=3, ts=np.array([0.1, 1.0]))
    for scale in (1e-30, 1e-10, 1e10, 1e30):
        yield f"sig sphere x{scale:g}", (lambda s=scale: cs(_sphere(s), k=6, n_times=4))
    for dt in (np.float16, np.float32, np.float64):
        yield f"sig {np.dtype(dt).name} verts", (lambda d=dt: cs(_sphere(dtype=d), k=6, n_times=4))
    yield "sig square k=5 (boundary)", lambda: cs(square(4), k=5, n_times=4)
    yield "hks k=1", lambda: ch(_sphere(), k=1, n_times=4)
    yield "hks k=n", lambda: ch(_sphere(), k=42, n_times=4)
    yield "hks 3 spheres k=3", lambda: ch(_spheres(3), k=3, n_times=4)
    yield "hks 3 spheres k=4", lambda: ch(_spheres(3), k=4, n_times=4)
    yield "hks dirichlet square k=1", lambda: ch(square(4), k=1, n_times=4, bc0="dirichlet")
    yield "hks sphere x1e-30", lambda: ch(_sphere(1e-30), k=6, n_times=4)
    yield "hks sphere x1e30", lambda: ch(_sphere(1e30), k=6, n_times=4)
    yield "hks float16 verts", lambda: ch(_sphere(dtype=np.float16), k=6, n_times=4)
    yield "match tetra/tetra", lambda: jghks.match_meshes(_tetra(), _tetra())
    yield "match tetra/sphere", lambda: jghks.match_meshes(_tetra(), _sphere(sub=2))
    yield "match k_eig=1", lambda: jghks.match_meshes(_sphere(sub=2), _sphere(sub=2), k_eig=1)
    yield "match sphere x1e3 k_eig=8", lambda: jghks.match_meshes(
        _sphere(sub=2), _sphere(1e3, sub=2), k_eig=8)
    yield "load_signatures no store", lambda: jghks.load_signatures("/nonexistent-store", "x")
    yield "load_signatures ../x", lambda: jghks.load_signatures("/nonexistent-store", "../x")


CASES = list(_cases())


def _finite(value, label):
    if isinstance(value, dict):
        for key, v in value.items():
            if key != "metadata":
                _finite(v, f"{label}[{key}]")
        for key in ("evals0", "evals1"):
            if key in value:
                assert np.min(value[key]) >= 0, f"{label}: negative {key}"
        return
    arr = np.asarray(value)
    if np.issubdtype(arr.dtype, np.number):
        assert np.all(np.isfinite(arr)), f"{label}: non-finite values"


@pytest.mark.parametrize("label, call", CASES, ids=[c[0] for c in CASES])
def test_public_entry_points(label, call):
    try:
        out = call()
    except ValueError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg.strip(), (label, msg)
        assert not any(w in msg for w in RAW_WORDS), (label, msg)
        return
    _finite(out, label)
    if label.startswith("match"):
        assert out.min() >= 0 and out.max() < 162


# ------------------------------------------------------------------ the command line
def _obj(path, mesh):
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in np.asarray(mesh.verts, float)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    path.write_text("\n".join(lines) + "\n")


# (command, mesh, options, expected exit status): 0 a finite result, 2 a one-line refusal
CLI = [
    ("check", "sphere", [], 0), ("check", "spheres", [], 0), ("check", "triangle", [], 0),
    ("spectra", "sphere", ["-k", "1"], 0), ("spectra", "sphere", ["-k", "42"], 0),
    ("spectra", "sphere", ["-k", "43"], 2), ("spectra", "triangle", ["-k", "3"], 0),
    ("compute", "sphere", ["-k", "1"], 2), ("compute", "sphere", ["-k", "1", "--hks-only"], 2),
    ("compute", "spheres", ["-k", "2", "--hks-only"], 2),
    ("compute", "spheres", ["-k", "3", "--hks-only"], 0), ("compute", "spheres", ["-k", "5"], 0),
    ("compute", "sphere", ["-k", "0"], 2), ("compute", "triangle", ["-k", "3"], 0),
    ("compute", "tiny", ["-k", "6"], 2),  # 1/area beyond float32: refused, --float64 says how
    ("compute", "tiny", ["-k", "6", "--float64"], 0),
    ("compute", "huge", ["-k", "6"], 2),  # 1/area below float32's range: refused likewise
    ("compute", "huge", ["-k", "6", "--float64"], 0),
]
MESHES = {"sphere": lambda: _sphere(), "spheres": lambda: _spheres(2), "triangle": _triangle,
          "tiny": lambda: _sphere(1e-30), "huge": lambda: _sphere(1e30)}


@pytest.mark.parametrize("command, mesh, extra, expected", CLI,
                         ids=[f"{c}-{m}-{' '.join(e)}" for c, m, e, _ in CLI])
def test_command_line(tmp_path, capsys, command, mesh, extra, expected):
    path = tmp_path / f"{mesh}.obj"
    _obj(path, MESHES[mesh]())
    out = tmp_path / "o.npz"
    argv = [command, str(path), *extra] + (["-o", str(out), "--times", "4"]
                                           if command == "compute" else [])
    code = main(argv)
    err = capsys.readouterr().err
    assert code == expected, (argv, code, err[-300:])
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if line.startswith("jghks:")]
    if code == 0:
        assert not errors, errors
        if command == "compute":
            with np.load(out) as data:
                _finite({k: data[k] for k in data.files}, " ".join(argv))
    else:
        assert code == 2 or (command == "check" and code == 1), (code, err)
        if code == 2:
            assert len(errors) == 1 and not any(w in errors[0] for w in RAW_WORDS), errors
