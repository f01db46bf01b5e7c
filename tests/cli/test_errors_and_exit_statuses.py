"""The command's errors (issues 7 and 16): one line, never a traceback, with the documented exit
status; refusals before solving; messages that say what is wrong."""

from __future__ import annotations
import json
import re
import numpy as np
import pytest
import jghks
from jghks.cli import main as cli
from jghks.api import compute as pipeline
from helpers import DATA, double_cone, moebius, octahedron, run_cli, tiny_folder, write_obj


SPHERE = str(DATA / "sphere.obj")


# ============================================================================ the zoo
def test_empty_file(tmp_path):
    p = tmp_path / "empty.obj"
    p.write_text("")
    with pytest.raises(ValueError, match="empty.obj"):
        jghks.load_mesh(p)
    with pytest.raises(ValueError, match="empty.obj"):
        jghks.load_mesh(p, repair=True)
    res = run_cli("check", str(p))
    assert res.returncode == 2 and "Traceback" not in res.stderr + res.stdout
    assert "no faces" in res.stdout and "not repairable" in res.stdout


def test_non_finite_in_a_file_is_one_line(tmp_path):
    v, f = octahedron()
    p = tmp_path / "nan.obj"
    write_obj(p, v, f)
    p.write_text(p.read_text().replace("v 1.0 0.0 0.0", "v nan 0.0 0.0"))
    for args in (["check", str(p)], ["compute", str(p), "-o", str(tmp_path / "o.npz"),
                                     "--repair"]):
        res = run_cli(*args)
        assert res.returncode == 2, res.stderr
        assert "Traceback" not in res.stderr
        assert re.search(r"(?i)nan|infinite|could not be read", res.stderr + res.stdout)
    assert not (tmp_path / "o.npz").exists()


def test_moebius_on_the_command_line(tmp_path):
    v, f = moebius()
    p = write_obj(tmp_path / "moebius.obj", v, f)
    res = run_cli("check", str(p), "--repair")
    assert res.returncode == 2 and "not repairable" in res.stdout
    res = run_cli("compute", str(p), "--repair", "-o", str(tmp_path / "m.npz"))
    assert res.returncode == 2 and "non-orientable" in res.stderr
    assert len([ln for ln in res.stderr.splitlines() if "error" in ln]) == 1


# ============================================================================ command line
def test_cli_memory_limit_is_one_line(tmp_path):
    res = run_cli("compute", SPHERE, "-o", str(tmp_path / "s.npz"), "--memory-limit", "0.0001")
    assert res.returncode == 2 and "needs about" in res.stderr and "--memory-limit" in res.stderr
    assert len([ln for ln in res.stderr.splitlines() if "error" in ln]) == 1
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("exc, code, text", [
    (jghks.SolverError("ARPACK skipped eigenvalues"), 3, "solver error: ARPACK skipped"),
    (RuntimeError("boom\nsecond line"), 3, "internal error: RuntimeError: boom second line"),
    (KeyboardInterrupt(), 130, "interrupted"),
    (ValueError("bad mesh"), 2, "error: bad mesh"),
])
def test_exit_codes(tmp_path, monkeypatch, capsys, exc, code, text):
    def fail(*a, **k):
        raise exc

    monkeypatch.setattr(pipeline, "compute_signatures", fail)
    out = tmp_path / "o.npz"
    assert cli.main(["compute", SPHERE, "-o", str(out), "-k", "5"]) == code
    err = capsys.readouterr().err
    assert text in err and "Traceback" not in err
    assert len([ln for ln in err.splitlines() if not ln.startswith("[jghks]")]) == 1
    assert not out.exists()


def test_check_exit_codes(tmp_path):
    v, f = double_cone(8)
    cone = write_obj(tmp_path / "cone.obj", v, f)
    assert run_cli("check", SPHERE).returncode == 0
    res = run_cli("check", str(cone))
    assert res.returncode == 1 and "usable with --repair" in res.stdout
    assert "split 1 non-manifold vertices" in res.stdout
    assert run_cli("check", str(cone), "--repair").returncode == 0
    assert run_cli("check", str(tmp_path / "missing.obj")).returncode == 2


def test_compute_repair_writes_the_vertex_map(tmp_path):
    v, f = octahedron()
    # a duplicate of vertex 0 used by two faces, and an unreferenced vertex in front
    v2 = np.concatenate([[[9.0, 9, 9]], v, v[:1]])
    f2 = f + 1
    f2[:2][f2[:2] == 1] = 7
    src = write_obj(tmp_path / "messy.obj", v2, f2)
    npz = tmp_path / "messy.npz"
    res = run_cli("compute", str(src), "--repair", "-o", str(npz), "-k", "5", "--times", "3")
    assert res.returncode == 0, res.stderr
    assert "merged 1 duplicate vertices" in res.stderr
    assert "dropped 1 unreferenced vertices" in res.stderr
    with np.load(npz) as data:
        vm, fm = data["vertex_map"], data["face_map"]
        np.testing.assert_array_equal(data["verts"], v2[vm])
        np.testing.assert_array_equal(np.sort(vm), np.arange(1, 7))
        np.testing.assert_array_equal(fm, np.arange(8))
        # every output face is an input face with the input's own vertex indices
        np.testing.assert_array_equal(np.sort(vm[data["faces"]], axis=1),
                                      np.sort(np.where(f2 == 7, 1, f2)[fm], axis=1))
        meta = json.loads(str(data["metadata"]))
        assert len(meta["mesh"]["repairs"]) == 2


def test_spectra_command_with_repair(tmp_path):
    v, f = double_cone(8)
    cone = write_obj(tmp_path / "cone.obj", v, f)
    res = run_cli("spectra", str(cone), "-k", "6")
    assert res.returncode == 2 and "non-manifold vertices" in res.stderr
    res = run_cli("spectra", str(cone), "-k", "6", "--repair")
    assert res.returncode == 0, res.stderr
    assert "warning: cone.obj: repair: split 1 non-manifold vertices" in res.stderr
    assert "zero eigenvalues: 2 (components: 2)" in res.stdout
    res = run_cli("spectra", str(cone), "-k", "6", "--repair", "--largest-component")
    assert res.returncode == 0 and "zero eigenvalues: 1 (components: 1)" in res.stdout


def test_spectra_command_memory_and_k(tmp_path):
    res = run_cli("spectra", SPHERE, "-k", "5", "--memory-limit", "0.00001")
    assert res.returncode == 2 and "needs about" in res.stderr
    res = run_cli("spectra", SPHERE, "-k", "100000")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert len([ln for ln in res.stderr.splitlines() if "error" in ln]) == 1


def test_outputs_that_would_destroy_or_fail_are_refused_before_solving(tmp_path, monkeypatch):
    """Items 2 and 9: `compute in.obj -o o.npz --png in.obj` replaced the mesh by a PNG,
    `--png a.npz -o a.npz` the result, `render a.npz -o a.npz` its own input, `render -o
    fig.txt` wrote a PNG under any name; an unwritable -o was found after the whole solve."""
    import shutil

    from jghks.api import compute as pipeline

    mesh = tmp_path / "in.obj"
    shutil.copy(SPHERE, mesh)
    before = mesh.read_bytes()
    monkeypatch.setattr(pipeline, "compute_signatures",
                        lambda *a, **k: (_ for _ in ()).throw(AssertionError("solved")))
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    cases = [
        (["compute", mesh, "-o", tmp_path / "o.npz", "--png", mesh], "must end in .png"),
        (["compute", mesh, "-o", tmp_path / "o.npz", "--ply", tmp_path / "in.obj"], ".ply"),
        (["compute", mesh, "-o", tmp_path / "a.npz", "--png", tmp_path / "a.npz"], ".png"),
        (["compute", mesh, "-o", tmp_path / "d.npz", "--png", tmp_path / "d.png",
          "--ply", tmp_path / "d.png"], ".ply"),
        (["compute", mesh, "-o", tmp_path], "must end in .npz"),
        (["compute", mesh, "-o", ro / "o.npz"], "not writable"),
        (["render", tmp_path / "a.npz", "-o", tmp_path / "fig.txt"], "must end in .png"),
    ]
    import os

    for argv, message in cases:
        if "not writable" in message and os.geteuid() == 0:
            continue  # root writes anywhere: nothing to refuse
        res = run_cli(*argv)
        assert res.returncode == 2 and message in res.stderr, (argv, res.stderr)
        assert len(res.stderr.strip().splitlines()) == 1
    (tmp_path / "x.npz").mkdir()
    res = run_cli("compute", mesh, "-o", tmp_path / "x.npz")
    assert res.returncode == 2 and "is a folder" in res.stderr
    res = run_cli("compute", mesh, "-o", tmp_path / "o.npz", "--png", tmp_path / "o.png",
                  "--ply", tmp_path / "o.ply")
    assert "solved" in res.stderr  # a valid set of outputs goes on to the solve
    assert mesh.read_bytes() == before


PEERS = """
import socket, struct, sys, threading, time
import jghks
ANSWERS = {"silent": None, "http": b"HTTP/1.1 400 Bad Request\\r\\n\\r\\n",
           "frames": struct.pack("<QQQ", 16, 1, 1 << 44), "noise": bytes(range(256)) * 64}
def serve(server, answer):
    held = []
    while True:
        conn, _ = server.accept()
        held.append(conn)  # a silent peer keeps the connection open and says nothing
        if answer is not None:
            try:
                conn.sendall(answer)
            except OSError:
                pass
for name, answer in ANSWERS.items():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    threading.Thread(target=serve, args=(server, answer), daemon=True).start()
    t = time.perf_counter()
    try:
        jghks.run_batch([sys.argv[1]], sys.argv[2] + name, k=6, n_times=4, progress=False,
                        scheduler=f"tcp://127.0.0.1:{server.getsockname()[1]}",
                        connect_timeout=2.0)
        print(name, "none", "no error")
    except ValueError as exc:
        print(name, f"{time.perf_counter() - t:.1f}", " ".join(str(exc).split()))
"""


def test_a_peer_that_is_not_a_dask_scheduler_is_named_within_the_timeout(tmp_path):
    """Item 6: --scheduler pointing at a port that accepts and never answers hung forever
    (Client(timeout=) alone still does); one that answers garbage was reported as "out of
    memory" (Dask reads a frame length from it and tries to allocate it). Now each is one
    error within the timeout that says what was found, and the process exits."""
    import subprocess
    import sys

    import pytest

    pytest.importorskip("distributed")
    d = tiny_folder(tmp_path)
    out = subprocess.run([sys.executable, "-c", PEERS, str(d), str(tmp_path / "s")],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-1500:]
    lines = dict(line.split(" ", 1) for line in out.stdout.splitlines())
    assert set(lines) == {"silent", "http", "frames", "noise"}, out.stdout
    for name, line in lines.items():
        seconds, message = line.split(" ", 1)
        expected = ("did not answer as a Dask scheduler" if name == "silent"
                    else "its answer is not Dask's protocol")
        assert seconds != "none" and float(seconds) < 30 and expected in message, (name, line)
        assert "out of memory" not in message


def test_messages_say_what_is_wrong(tmp_path):
    """Item 11 (in part): a gzip or binary file given as OBJ said "No module named
    'charset_normalizer'"; a folder said "no such file"; a 2-D OBJ "cannot reshape"; `render`
    on a mesh "pickled (object) data"; memory_limit=nan disabled the check and -1 said
    "-0.00 GiB"."""
    import gzip

    import pytest

    from jghks.api import resources

    obj = DATA / "sphere.obj"
    (tmp_path / "z.obj").write_bytes(gzip.compress(obj.read_bytes()))
    (tmp_path / "b.obj").write_bytes(bytes(range(256)) * 8)
    (tmp_path / "flat.obj").write_text("v 0 0\nv 1 0\nv 0 1\nf 1 2 3\n")
    (tmp_path / "d.obj").mkdir()
    for name, message in (("z.obj", "gzip-compressed"), ("b.obj", "not a text file"),
                          ("flat.obj", "3 coordinates"), ("d.obj", "is a folder")):
        res = run_cli("check", tmp_path / name)
        assert res.returncode == 2 and message in res.stderr, (name, res.stderr)
        assert "charset_normalizer" not in res.stderr and "reshape" not in res.stderr
    res = run_cli("render", obj, "-o", tmp_path / "f.png")
    assert res.returncode == 2 and "render reads the .npz file" in res.stderr
    for bad in (float("nan"), -1.0, 0.0):
        with pytest.raises(ValueError, match="memory_limit must be a number of bytes > 0"):
            resources.check_fits(100, 300, 200, 10, 10, limit=bad)
    assert resources.check_fits(100, 300, 200, 10, 10, limit=float("inf")) > 0
