"""Meshes and paths shared by the tests."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import itertools
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import jghks

DATA = Path(__file__).resolve().parent / "data"


#: ``JGHKS_FULL_FUZZ=1``: the fault-injection and fuzz tests (marker ``fuzz``) run their full rounds;
#: by default they run a short, fixed form, as CI's ``python -m pytest -q`` does
FULL_FUZZ = os.environ.get("JGHKS_FULL_FUZZ", "") not in ("", "0")


def fuzz_size(short: int, full: int, env: str | None = None) -> int:
    """How many rounds or examples a ``fuzz`` test runs: ``$env`` when set, else ``full`` with
    ``JGHKS_FULL_FUZZ=1``, else ``short`` (the suite's default)."""
    if env and os.environ.get(env):
        return int(os.environ[env])
    return full if FULL_FUZZ else short


def shared_dir() -> Path:
    """../shared beside the repository (override with JGHKS_SHARED); skip when absent."""
    root = Path(os.environ.get("JGHKS_SHARED", Path(__file__).resolve().parents[2] / "shared"))
    if not root.is_dir():
        pytest.skip(f"shared data folder {root} not found")
    return root


def shared_mesh(rel: str) -> jghks.Mesh:
    return jghks.load_mesh(shared_dir() / "meshes" / rel)


def equilateral_triangle() -> jghks.Mesh:
    verts = [[0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0]]
    return jghks.Mesh.from_arrays(verts, [[0, 1, 2]], name="equilateral")


def equilateral_pair() -> jghks.Mesh:
    """Two unit equilateral triangles sharing the edge [1, 2] (a 60-degree rhombus)."""
    h = np.sqrt(3) / 2
    verts = [[0, 0, 0], [1, 0, 0], [0.5, h, 0], [1.5, h, 0]]
    return jghks.Mesh.from_arrays(verts, [[0, 1, 2], [1, 3, 2]], name="equilateral-pair")


def obtuse_triangle() -> jghks.Mesh:
    """A thin triangle, obtuse at vertex 2: its circumcentric dual area is negative at 0 and 1."""
    return jghks.Mesh.from_arrays(
        [[0, 0, 0], [1, 0, 0], [0.5, 0.01, 0]], [[0, 1, 2]], name="obtuse"
    )


def rigid_motion(verts: np.ndarray, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return verts @ q.T + rng.standard_normal(3)


def octahedron() -> tuple[np.ndarray, np.ndarray]:
    """(verts, faces) of the unit octahedron, consistently oriented with outward normals.

    Vertices 0:+x 1:-x 2:+y 3:-y 4:+z 5:-z; one face per octant.
    """
    verts = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    faces = []
    for sx, sy, sz in itertools.product((1, -1), repeat=3):
        f = [0 if sx > 0 else 1, 2 if sy > 0 else 3, 4 if sz > 0 else 5]
        faces.append(f if sx * sy * sz > 0 else f[::-1])
    return verts, np.array(faces)


@dataclasses.dataclass
class CliResult:
    """What a run of the ``jghks`` command gave (the fields of ``subprocess.CompletedProcess``
    that the tests read)."""

    returncode: int
    stdout: str
    stderr: str


def run_cli(*args, cwd=None) -> CliResult:
    """``jghks ARGS`` in this process (``cli.main``), output captured: what a subprocess would
    see, without a fresh interpreter, JAX start-up and compiles per call."""
    from jghks.cli import main as cli

    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli.main([str(a) for a in args])
            except SystemExit as exc:  # argparse: usage errors (2), --help / --version (0)
                code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    finally:
        os.chdir(old)
    return CliResult(code, out.getvalue(), err.getvalue())


def run_cli_process(*args, cwd=None) -> subprocess.CompletedProcess:
    """``python -m jghks ARGS`` in a fresh process (the smoke tests of each subcommand)."""
    return subprocess.run([sys.executable, "-m", "jghks", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd)


def ref_edge_face_count(faces) -> dict[tuple[int, int], int]:
    """Brute force: {(lower, higher) vertex pair: number of faces using that edge}."""
    count: dict[tuple[int, int], int] = {}
    for f in faces:
        for j in range(3):
            e = tuple(sorted((int(f[j]), int(f[(j + 1) % 3]))))
            count[e] = count.get(e, 0) + 1
    return count


def x64(enabled: bool = True):
    """JAX in float64 (float32 with ``enabled=False``) inside a ``with`` block only: the tests
    run in JAX's default float32 unless they ask (:func:`jghks._jax.x64`)."""
    from jghks._jax import x64 as context

    return context(enabled)


def children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def alive(pid: int) -> bool:
    """Whether a process exists and is not a zombie (from /proc)."""
    try:
        return "Z" not in Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1][:3]
    except OSError:
        return False


def gone(pids, seconds: float) -> bool:
    """Whether every one of ``pids`` has ended within ``seconds``."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if not [p for p in pids if alive(p)]:
            return True
        time.sleep(0.1)
    return False


# ---------------------------------------------------------------- meshes written by tests
def write_obj(path, verts, faces=(), polys=()):
    text = "".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n"
                   for x, y, z in np.asarray(verts, float))
    text += "".join("f " + " ".join(str(i + 1) for i in face) + "\n"
                    for face in list(faces) + list(polys))
    path.write_text(text)
    return path


def moebius(n=12, w=0.3):
    u = 2 * np.pi * np.arange(n) / n

    def p(s):
        r = 1 + s * w * np.cos(u / 2)
        return np.stack([r * np.cos(u), r * np.sin(u), s * w * np.sin(u / 2)], axis=1)

    verts = np.concatenate([p(-1.0), p(1.0)])
    b, t = np.arange(n), n + np.arange(n)
    faces = []
    for i in range(n):
        bn, tn = (b[i + 1], t[i + 1]) if i < n - 1 else (t[0], b[0])
        faces += [[b[i], bn, tn], [b[i], tn, t[i]]]
    return verts, np.array(faces)


def closed_cone(n=10, sign=1.0):
    """A closed cone: apex 0 at the origin, a ring of n at z = sign, the base centre last."""
    u = 2 * np.pi * np.arange(n) / n
    ring = np.stack([np.cos(u), np.sin(u), np.full(n, sign)], axis=1)
    verts = np.concatenate([[[0.0, 0, 0]], ring, [[0, 0, sign]]])
    r = 1 + np.arange(n)
    rn = 1 + (np.arange(n) + 1) % n
    side = np.stack([np.zeros(n, int), rn, r], 1)
    base = np.stack([np.full(n, n + 1), r, rn], 1)
    faces = np.concatenate([side, base])
    return verts, faces if sign > 0 else faces[:, ::-1]


def double_cone(n=10):
    """Two closed cones glued at their apex: one pinched vertex, two fans."""
    v1, f1 = closed_cone(n, 1.0)
    v2, f2 = closed_cone(n, -1.0)
    f2 = np.where(f2 == 0, 0, f2 + len(v1) - 1)  # the second apex is vertex 0 too
    return np.concatenate([v1, v2[1:]]), np.concatenate([f1, f2])


def tiny_folder(tmp_path):
    from jghks.mesh import shapes

    d = tmp_path / "meshes"
    d.mkdir()
    m = shapes.icosphere(1)
    lines = [f"v {x} {y} {z}" for x, y, z in m.verts] + [f"f {a + 1} {b + 1} {c + 1}"
                                                          for a, b, c in m.faces]
    (d / "ico.obj").write_text("\n".join(lines) + "\n")
    return d
