"""Issue 16 (reliability): each defect reproduced on 0.2, as a regression test."""

from __future__ import annotations

import re

import jax.numpy as jnp
import numpy as np
from helpers import DATA, run_cli, x64

import jghks

SPHERE = str(DATA / "sphere.obj")


def test_large_time_scales_give_the_limit_not_nan(tmp_path):
    """Item 8: `compute sphere.obj -k 20 --times 100,400` wrote NaN in every _normalized key
    (0/0 once int tr K1 underflows) and exited 0. The sums now run relative to the smallest
    eigenvalue: the normalized GHKS tends to the first eigenspace's own ratio, which is what
    it must be at large t.
    """
    from jghks.files import contents as results

    out, small = tmp_path / "s.npz", tmp_path / "default.npz"
    res = run_cli("compute", SPHERE, "-k", "20", "--ts", "100,400", "-o", out,
                  "--keys", "all", "--float64")
    assert res.returncode == 0, res.stderr
    assert run_cli("compute", SPHERE, "-k", "20", "--ts", "100,400", "-o", small
                   ).returncode == 0
    with np.load(out) as r:
        got = {key: r[key] for key in r.files if key != "metadata"}
    with np.load(small) as r:  # the default file: float32 ratios, the rest derived from them
        derived = results.complete({key: r[key] for key in r.files}, results.ALL)
    for key, val in got.items():
        assert np.all(np.isfinite(val)) and np.all(np.isfinite(derived[key])), key
    assert got["ghks_integrated_trace"][-1] == 0.0  # it does underflow (exp(-2 * 400))
    # the same ratio evaluated directly in NumPy, every weight relative to the first one:
    # sum_i e^-(lam_i - lam_1) t |v_i|^2 / sum_i e^-(lam_i - lam_1) t int |v_i|^2
    mesh = jghks.load_mesh(SPHERE)
    s1 = jghks.spectrum1(mesh, 20)
    with x64():
        g = jghks.face_geometry(mesh, jnp.float64)
        v = np.asarray(jghks.whitney_vectors(jnp.asarray(s1.evecs), g))  # (k, f, 2)
    w = np.exp(-(s1.evals - s1.evals.min()) * 400.0)
    density = np.einsum("k,kfa->f", w, v * v)
    np.testing.assert_allclose(got["ghks_trace_normalized"][-1],
                               density / (density @ mesh.areas), rtol=1e-9)
    scaled = got["hks_scaled"][-1]  # Neumann: the constant mode, 1 / area
    np.testing.assert_allclose(scaled, 1.0 / mesh.total_area, rtol=1e-6)


def test_outputs_get_the_mode_of_the_umask(tmp_path):
    """Item 7: compute, render and demo wrote 0600 files under umask 022 (and replacing a
    0644 file left it 0600); store entries were forced to 0644 under umask 077."""
    import os
    import stat

    from jghks.files import store as st

    old = os.umask(0o022)
    try:
        for mask, want in ((0o022, 0o644), (0o077, 0o600), (0o002, 0o664)):
            os.umask(mask)
            out = tmp_path / f"s{mask:o}.npz"
            out.write_bytes(b"")
            os.chmod(out, 0o644)  # replacing an existing file gives the new file the umask mode
            res = run_cli("compute", SPHERE, "-k", "6", "--times", "3", "-o", out,
                          "--png", tmp_path / f"f{mask:o}.png")
            assert res.returncode == 0, res.stderr
            entry = st.write_entry(tmp_path / f"store{mask:o}", "m", {"x": np.zeros(2)})
            for path in (out, tmp_path / f"f{mask:o}.png", entry):
                assert stat.S_IMODE(path.stat().st_mode) == want, (path, oct(mask))
    finally:
        os.umask(old)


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


def test_api_types_are_checked_with_value_errors(tmp_path):
    """Item 14: complex vertices lost their imaginary part with a warning only; faces as text
    or complex raised TypeError; a bytes path said "unsupported format b'.obj'";
    load_mesh(p, repair="no") was treated as true."""
    import os

    import pytest

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2]])
    for verts, faces, message in ((v + 1j, f, "verts is complex"),
                                  (v, f.astype(complex), "faces is complex"),
                                  (v, np.array([["0", "1", "2"]]), "faces must be numbers"),
                                  (v.astype(str), f, "verts must be numbers")):
        with pytest.raises(ValueError, match=message):
            jghks.Mesh.from_arrays(verts, faces)
    assert jghks.load_mesh(os.fsencode(SPHERE)).n_verts == jghks.load_mesh(SPHERE).n_verts
    for bad in ("no", "yes", 1, None):
        with pytest.raises(ValueError, match="repair must be True or False"):
            jghks.load_mesh(SPHERE, repair=bad)


def _inside_array(path, member: str) -> int:
    """A byte offset in the middle of ``member``'s data in the uncompressed .npz ``path`` (the
    middle of the file can be a zip header field that no reader checks, such as a time)."""
    import zipfile

    with zipfile.ZipFile(path) as z:
        info = z.getinfo(member)
    data_start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    return data_start + info.compress_size // 2


def _tiny_folder(tmp_path):
    from jghks.mesh import shapes

    d = tmp_path / "meshes"
    d.mkdir()
    m = shapes.icosphere(1)
    lines = [f"v {x} {y} {z}" for x, y, z in m.verts] + [f"f {a + 1} {b + 1} {c + 1}"
                                                          for a, b, c in m.faces]
    (d / "ico.obj").write_text("\n".join(lines) + "\n")
    return d


BATCH = ["-k", "6", "--times", "4", "--no-progress", "--workers", "0"]


def test_a_link_in_place_of_the_lock_is_never_followed(tmp_path):
    """Item 5: STORE/.lock was opened with mode "w", following symlinks: a link there made
    the next batch truncate its target."""
    d = _tiny_folder(tmp_path)
    store = tmp_path / "store"
    store.mkdir()
    victim = tmp_path / "precious.txt"
    victim.write_text("do not truncate")
    (store / ".lock").symlink_to(victim)
    res = run_cli("batch", d, "-o", store, *BATCH)
    assert res.returncode == 2 and "lock file" in res.stderr, res.stderr
    assert victim.read_text() == "do not truncate"


def test_a_hand_edited_index_of_the_wrong_shape_is_a_store_error(tmp_path):
    """Item 13: an index.json of the wrong structure ([], null, a record as a string) gave
    exit 3 (an internal error) instead of a clear store error."""
    d = _tiny_folder(tmp_path)
    store = tmp_path / "store"
    assert run_cli("batch", d, "-o", store, *BATCH).returncode == 0
    import json

    index = store / "index.json"
    fmt = json.loads(index.read_text())["format"]
    for text in ("[]", "null", json.dumps({"format": fmt, "entries": {"ico": "done"}}),
                 json.dumps({"format": fmt, "entries": []})):
        index.write_text(text)
        res = run_cli("batch", d, "-o", store, *BATCH)
        assert res.returncode == 2 and "index" in res.stderr and "delete" in res.stderr, (
            text, res.returncode, res.stderr)
        assert len(res.stderr.strip().splitlines()) == 1


def test_a_damaged_entry_is_recomputed_and_never_fatal(tmp_path):
    """Item 1: one truncated store entry made every later batch run exit 3 (BadZipFile from
    entry_key); a bit-flipped entry was skipped as done forever and load_signatures raised
    BadZipFile; `render` on a truncated or empty .npz exited 3. Entries now carry their
    SHA-256 in the index, checked on skip and on load."""
    d = _tiny_folder(tmp_path)
    store = tmp_path / "store"
    assert run_cli("batch", d, "-o", store, *BATCH).returncode == 0
    entry = store / "entries" / "ico.npz"
    good = entry.read_bytes()
    assert jghks.list_signatures(store)["ico"]["entry_sha256"]
    flipped = bytearray(good)
    flipped[_inside_array(entry, "hks_scaled.npy")] ^= 0x01  # the zip still opens
    for damaged, what in ((good[: len(good) // 3], "truncated"), (bytes(flipped), "bit flip"),
                          (b"", "empty")):
        entry.write_bytes(damaged)
        try:
            jghks.load_signatures(store, "ico")
        except ValueError as exc:
            assert "re-run `jghks batch`" in str(exc), what
        else:
            raise AssertionError(f"{what}: a damaged entry loaded")
        res = run_cli("render", entry, "-o", tmp_path / "f.png")
        assert res.returncode == 2, (what, res.stderr)
        res = run_cli("batch", d, "-o", store, *BATCH)
        assert res.returncode == 0 and "1 done, 0 skipped" in res.stderr, (what, res.stderr)
        np.testing.assert_array_equal(jghks.load_signatures(store, "ico")["hks_scaled"],
                                      np.load(__import__("io").BytesIO(good))["hks_scaled"])
    res = run_cli("batch", d, "-o", store, *BATCH)
    assert "0 done, 1 skipped" in res.stderr  # an intact entry is still skipped


def test_temporaries_of_a_killed_compute_are_removed_by_the_next_one(tmp_path):
    """Item 10: SIGKILL during `compute` left a hidden .jghks-*.npz forever. Temporaries carry
    their writer's pid; the next compute into that folder removes those of dead processes
    (and leaves a live writer's alone)."""
    import os
    import subprocess
    import sys

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    stale = tmp_path / f".jghks-{dead}-abc123.npz"
    stale.write_bytes(b"half a file")
    live = tmp_path / f".jghks-{os.getpid()}-def456.npz"
    live.write_bytes(b"being written")
    res = run_cli("compute", SPHERE, "-k", "6", "--times", "3", "-o", tmp_path / "o.npz")
    assert res.returncode == 0, res.stderr
    assert not stale.exists() and live.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [live.name, "o.npz"]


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
    d = _tiny_folder(tmp_path)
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
