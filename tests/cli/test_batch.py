"""`jghks batch`: the store, the cache, failures, resumption after a kill, Dask, sharding."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

import jghks
from jghks.cli import batch, main as cli, exits, workers
from jghks.mesh import shapes
from jghks.files import store as st
from helpers import children as _children, gone as _gone

ROOT = Path(__file__).resolve().parents[2]
OPTS = dict(k=8, n_times=6)  # tiny: the tests are about the machinery, not the numbers
ARGS = ["-k", "8", "--times", "6", "--no-progress"]
BROKEN = "v 0 0 0\nv 1 0 0\nf 1 2 3\n"  # a face on a vertex that does not exist


def write_obj(mesh: jghks.Mesh, path: Path) -> None:
    trimesh.Trimesh(mesh.verts, mesh.faces, process=False).export(path)


def small_meshes() -> list[jghks.Mesh]:
    return [shapes.icosphere(1), shapes.torus(10, 6), shapes.square(6)]


@pytest.fixture
def folder(tmp_path) -> Path:
    """Three small meshes (one with boundary, one of genus 1) and one broken file."""
    d = tmp_path / "meshes"
    d.mkdir()
    for m in small_meshes():
        write_obj(m, d / f"{m.name}.obj")
    (d / "broken.obj").write_text(BROKEN)
    return d


def entries(store: Path) -> dict[str, int]:
    return {p.relative_to(store / "entries").with_suffix("").as_posix(): p.stat().st_mtime_ns
            for p in (store / "entries").rglob("*.npz") if not p.name.startswith(".")}


def temporaries(store: Path) -> list[Path]:
    return [p for p in store.rglob(".jghks-*")]


def run_cli(argv, capsys):
    rc = cli.main(argv)
    return rc, capsys.readouterr().err


def test_three_done_one_failed_then_second_run_does_no_work(folder, tmp_path, capsys,
                                                            monkeypatch):
    store = tmp_path / "store"
    rc, err = run_cli(["batch", str(folder), "-o", str(store), "--workers", "2", *ARGS[:-1]],
                      capsys)
    assert rc == exits.EXIT_FAILED == 1
    assert "3 done, 0 skipped, 1 failed" in err and "failed broken: ValueError" in err
    assert "4/4" in err and "done=3 skipped=0 failed=1" in err  # the progress bar's last state
    index = jghks.list_signatures(store)
    assert {n: r["status"] for n, r in index.items()} == {
        "broken": "failed", "icosphere1": "done", "torus10x6": "done", "square6": "done"}
    assert "could not be read" in index["broken"]["error"]
    first = entries(store)
    assert sorted(first) == ["icosphere1", "square6", "torus10x6"]
    assert not temporaries(store)

    # the stored numbers are those of compute_signatures with the same options
    torus = shapes.torus(10, 6)
    ref = jghks.compute_signatures(jghks.load_mesh(folder / "torus10x6.obj"), k=8, n_times=6)
    got = jghks.load_signatures(store, "torus10x6")
    assert set(got) == set(ref)
    for key in ("evals0", "evals1", "ts", "hks_ts"):  # small arrays: float64
        np.testing.assert_allclose(got[key], ref[key], rtol=1e-12)
    for key in ("hks", "ghks_trace", "ghks_det_vertex"):  # float32 entries, derived on load
        assert got[key].dtype == np.float32
        np.testing.assert_allclose(got[key], ref[key], rtol=0, atol=3e-7 * abs(ref[key]).max())
    np.testing.assert_allclose(got["verts"], torus.verts, atol=1e-6)  # OBJ keeps ~8 digits
    meta = got["metadata"]
    assert meta["parameters"]["k"] == 8 and meta["batch"]["key"] == index["torus10x6"]["key"]
    assert set(jghks.load_signatures(store, "square6", keys=["ghks_trace"])) == {
        "ghks_trace", "metadata"}
    with pytest.raises(ValueError, match=r"no entry 'broken' \(computed: icosphere1, square6"):
        jghks.load_signatures(store, "broken")

    # second run: nothing is sent to a worker, no entry rewritten, the failure reported again
    def no_work(jobs, workers, threads):
        assert not jobs, f"re-run dispatched {[j.name for j in jobs]}"
        return iter(())

    monkeypatch.setattr(batch, "local_results", no_work)
    rc, err = run_cli(["batch", str(folder), "-o", str(store), *ARGS], capsys)
    assert rc == 1
    assert "0 done, 3 skipped, 1 failed" in err and "recorded earlier" in err
    assert entries(store) == first


def test_options_and_content_decide_what_is_recomputed(folder, tmp_path):
    store = tmp_path / "store"
    (folder / "broken.obj").unlink()
    r = jghks.run_batch([folder], store, workers=0, progress=False, **OPTS)
    assert (len(r.done), len(r.skipped), r.failed, r.exit_status) == (3, 0, {}, 0)
    # other options: everything again, and the entries say so
    r = jghks.run_batch([folder], store, workers=0, progress=False, k=7, n_times=6)
    assert len(r.done) == 3
    assert jghks.load_signatures(store, "square6")["metadata"]["parameters"]["k"] == 7
    # the same mesh written differently (new file bytes, same content): recognised, not redone
    m = jghks.load_mesh(folder / "square6.obj")
    text = "# rewritten\n" + "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in m.verts.tolist()) + \
        "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in m.faces.tolist())
    (folder / "square6.obj").write_text(text)
    before = entries(store)["square6"]
    r = jghks.run_batch([folder], store, workers=0, progress=False, k=7, n_times=6)
    assert (len(r.done), sorted(r.skipped)) == (0, ["icosphere1", "square6", "torus10x6"])
    assert entries(store)["square6"] == before
    # a changed mesh is recomputed
    write_obj(shapes.square(7), folder / "square6.obj")
    r = jghks.run_batch([folder], store, workers=0, progress=False, k=7, n_times=6)
    assert r.done == ["square6"]
    assert jghks.load_signatures(store, "square6")["verts"].shape == (49, 3)


def test_retry_failed_and_a_fixed_file(folder, tmp_path):
    store = tmp_path / "store"
    jghks.run_batch([folder / "broken.obj"], store, workers=0, progress=False, **OPTS)
    r = jghks.run_batch([folder / "broken.obj"], store, workers=0, progress=False,
                        retry_failed=True, **OPTS)
    assert "recorded earlier" not in r.failed["broken"] and r.exit_status == 1
    write_obj(shapes.icosphere(1), folder / "broken.obj")  # fixed: new bytes, so retried
    r = jghks.run_batch([folder / "broken.obj"], store, workers=0, progress=False, **OPTS)
    assert (r.done, r.failed, r.exit_status) == (["broken"], {}, 0)
    assert jghks.list_signatures(store)["broken"]["status"] == "done"


def test_inputs_and_store_errors(folder, tmp_path, capsys):
    (folder / "sub").mkdir()
    write_obj(shapes.square(3), folder / "sub" / "a.obj")
    (folder / ".hidden.obj").write_text(BROKEN)
    names = [n for n, _ in batch.find_meshes([folder])]
    assert names == ["broken", "icosphere1", "square6", "sub/a", "torus10x6"]
    write_obj(shapes.square(3), folder / "square6.off")
    with pytest.raises(ValueError, match="share the entry name 'square6'"):
        batch.find_meshes([folder])
    rc, err = run_cli(["batch", str(tmp_path / "nothing"), "-o", str(tmp_path / "s")], capsys)
    assert rc == 2 and "no such file or folder" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "afile").write_text("x")
    rc, err = run_cli(["batch", str(folder / "sub"), "-o", str(tmp_path / "afile")], capsys)
    assert rc == 2 and "is not a folder" in err
    with pytest.raises(ValueError, match="not a jghks store"):
        jghks.load_signatures(tmp_path / "s", "nope")
    # a second batch on a store in use refuses instead of interleaving writes
    store = tmp_path / "locked"
    store.mkdir()
    holder = batch._lock(store)
    try:
        with pytest.raises(ValueError, match="another `jghks batch` is writing"):
            jghks.run_batch([folder / "sub"], store, workers=0, progress=False, **OPTS)
    finally:
        holder.close()


def _start_batch(folder, store) -> subprocess.Popen:
    """``jghks batch folder -o store --workers 1`` in its own session (process group).

    A shell that starts the tests in the background (`cmd &`) leaves SIGINT ignored, and
    children inherit that: the run installs Python's handler itself, as in a terminal (not a
    preexec_fn, which runs Python code between fork and exec of a multithreaded process).
    """
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    argv = ["jghks", "batch", str(folder), "-o", str(store), "--workers", "1", *ARGS]
    code = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler);"
            f" sys.argv = {argv!r}; runpy.run_module('jghks', run_name='__main__')")
    return subprocess.Popen([sys.executable, "-c", code], env=env, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _batch_until_first_entry(tmp_path, n=4):
    """Four tori in a folder, a batch over them started, and returned once the first entry is
    stored (or the batch ended): (folder, store, n, proc)."""
    folder = tmp_path / "meshes"
    folder.mkdir()
    for i in range(n):  # ~0.2 s each: one size bucket, so only the first one compiles
        write_obj(shapes.torus(36 + 2 * i, 18), folder / f"t{i}.obj")
    store = tmp_path / "store"
    proc = _start_batch(folder, store)
    while not entries(store) and proc.poll() is None:
        time.sleep(0.01)
    return folder, store, n, proc


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT, signal.SIGTERM])
def test_killed_in_the_middle_then_resumed(tmp_path, sig, capsys):
    """SIGINT to the group (Ctrl-C), SIGTERM to the main process alone (`kill PID`: 0.2 died
    at once and left its workers computing), SIGKILL to the main process alone (its workers
    must not outlive it: 0.2's went on writing entries without the lock)."""
    folder, store, n, proc = _batch_until_first_entry(tmp_path)
    workers_ = _children(proc.pid)
    try:
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # the whole group, as Ctrl-C in a terminal does
        else:
            os.kill(proc.pid, sig)  # the main process only
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert workers_ and _gone(workers_, 10), "a worker outlived the batch"
    assert 1 <= len(entries(store)) < n, "the run was not stopped in the middle"
    if sig == signal.SIGTERM:
        assert proc.returncode == exits.EXIT_TERMINATED == 143 and "(interrupted)" in err
    if sig == signal.SIGINT:
        assert proc.returncode == exits.EXIT_INTERRUPTED and "(interrupted)" in err
    if sig != signal.SIGKILL:
        finished = [name for name, r in jghks.list_signatures(store).items()
                    if r["status"] == "done"]
        assert set(finished) <= set(entries(store))  # the index was saved on the way out
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    (store / "entries" / ".jghks-stale.npz").write_bytes(b"half a file")  # as a kill leaves
    rc, err = run_cli(["batch", str(folder), "-o", str(store), "--workers", "0", *ARGS], capsys)
    assert rc == 0 and "0 failed" in err
    assert sorted(entries(store)) == [f"t{i}" for i in range(n)]
    assert not temporaries(store)
    index = jghks.list_signatures(store)
    for name in entries(store):
        assert st.entry_key(st.entry_path(store, name)) == index[name]["key"]
        data = jghks.load_signatures(store, name)
        assert np.all(np.isfinite(data["ghks_trace"])) and data["ghks_trace"].shape[0] == 6


def test_dask_local_cluster_gives_the_local_numbers(folder, tmp_path, capsys):
    import distributed  # in the [test] extra: a missing one should fail, not skip
    (folder / "broken.obj").unlink()
    local = jghks.run_batch([folder], tmp_path / "local", workers=0, progress=False, **OPTS)
    assert len(local.done) == 3
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        rc, err = run_cli(["batch", str(folder), "-o", str(tmp_path / "dask"), "--scheduler",
                           cluster.scheduler_address, *ARGS], capsys)
    assert rc == 0 and "3 done" in err
    for name in local.done:
        a = jghks.load_signatures(tmp_path / "local", name)
        b = jghks.load_signatures(tmp_path / "dask", name)
        assert a["metadata"]["batch"]["key"] == b["metadata"]["batch"]["key"]
        for key in a:
            if key != "metadata":
                np.testing.assert_allclose(b[key], a[key], rtol=1e-12, atol=0)


def test_scheduler_without_dask_says_how_to_install(folder, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    rc, err = run_cli(["batch", str(folder), "-o", str(tmp_path / "s"), "--scheduler",
                       "tcp://127.0.0.1:8786", *ARGS], capsys)
    assert rc == 2 and "pip install 'jghks[dask]'" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "s").exists()  # refused before touching anything


SHARDED = textwrap.dedent("""
    import sys, jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp, numpy as np, jghks
    from jghks.kernels import sharding
    from jghks.mesh import shapes
    assert len(jax.devices()) == 2, jax.devices()
    mesh = shapes.torus(15, 7)  # 210 faces, 105 vertices: the vertex axis needs padding
    s1, s0 = jghks.spectrum1(mesh, 12), jghks.spectrum0(mesh, 12)
    ev, ev0, phi = jnp.asarray(s1.evals), jnp.asarray(s0.evals), jnp.asarray(s0.evecs)
    vec = jghks.whitney_vectors(jnp.asarray(s1.evecs), jghks.face_geometry(mesh))
    ts = jghks.time_scales(ev, 7)
    w = jnp.linspace(0.5, 1.5, 12)
    plain = jghks.ghks_invariants(ev, vec, ts, w)
    sharded = sharding.ghks_invariants_sharded(ev, vec, ts, w, chunk=32)
    assert len(sharded.trace.sharding.device_set) == 2, sharded.trace.sharding
    g = jghks.face_geometry(mesh)
    streamed = sharding.ghks_normalized_sharded(ev, jnp.asarray(s1.evecs), g, ts, w, chunk=32)
    assert len(streamed.smaller.sharding.device_set) == 2, streamed.smaller.sharding
    one = sharding.ghks_normalized_sharded(ev, jnp.asarray(s1.evecs), g, ts, w, chunk=32,
                                           devices=jax.devices()[:1])
    hks = sharding.hks_sharded(ev0, phi, ts)
    inside_jit = jax.jit(lambda v: sharding.ghks_invariants_sharded(ev, v, ts).det)(vec)
    out = {f"inv_{i}": np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(a).max()
           for i, (a, b) in enumerate(zip(plain, sharded))}
    out["hks"] = np.abs(hks - jghks.hks(ev0, phi, ts)).max() / np.abs(hks).max()
    for name in ("smaller", "larger", "integrated_trace"):
        a, b = getattr(one, name), getattr(streamed, name)
        out["normalized_" + name] = np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(a).max()
    out["jit"] = np.abs(inside_jit - jghks.ghks_invariants(ev, vec, ts).det).max()
    result = jghks.compute_signatures(jghks.load_mesh(sys.argv[1]), k=8, n_times=6)
    np.savez(sys.argv[2], **out, **{"pipeline_" + k: v for k, v in result.items()})
""")


def test_sharded_kernels_equal_unsharded(tmp_path):
    path = tmp_path / "torus.obj"
    write_obj(shapes.torus(10, 6), path)
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
           "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run([sys.executable, "-c", SHARDED, str(path), str(tmp_path / "o.npz")],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with np.load(tmp_path / "o.npz") as out:
        for key in ("inv_0", "inv_1", "inv_2", "inv_3", "hks", "jit", "normalized_smaller",
                    "normalized_larger", "normalized_integrated_trace"):
            assert out[key] < 1e-12, (key, out[key])
        # compute_signatures on two devices (sharded GHKS) equals this one-device process
        ref = jghks.compute_signatures(jghks.load_mesh(path), k=8, n_times=6)
        for key in ("ghks_smaller", "ghks_trace_normalized", "ghks_det_vertex", "hks"):
            np.testing.assert_allclose(out["pipeline_" + key], ref[key], rtol=1e-10,
                                       atol=1e-12 * np.abs(ref[key]).max())
        assert json.loads(str(out["pipeline_metadata"]))["mesh"]["n_faces"] == 120


def test_local_workers_keep_to_one_thread():
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from threadpoolctl import threadpool_info

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=ctx, initializer=workers.init_worker,
                             initargs=(1,)) as pool:
        blas = pool.submit(threadpool_info).result()
        xla = pool.submit(os.getenv, "XLA_FLAGS").result()
        omp = pool.submit(os.getenv, "OMP_NUM_THREADS").result()
    assert blas and all(d["num_threads"] == 1 for d in blas), blas
    assert workers.XLA_ONE_THREAD in xla and omp == "1"


def _pool_workers(parent: int) -> list[int]:
    """PIDs of the spawned pool workers under ``parent`` (not multiprocessing's resource
    tracker), from /proc."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            cmd = (stat.parent / "cmdline").read_bytes()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and b"spawn_main" in cmd:
            pids.append(int(stat.parent.name))
    return pids


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_a_dead_worker_is_replaced_and_its_mesh_retried(tmp_path):
    folder, store, n, proc = _batch_until_first_entry(tmp_path)
    try:
        victims = _pool_workers(proc.pid)
        assert len(victims) == 1, victims
        os.kill(victims[0], signal.SIGKILL)  # as the kernel's OOM killer would
        left = n - len(entries(store))
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert left >= 2, "the worker was not killed in the middle of the run"
    assert proc.returncode == 0, err[-2000:]  # without a fresh pool, the rest would fail
    assert "0 failed" in err and sorted(entries(store)) == [f"t{i}" for i in range(n)]
    assert not temporaries(store)


def test_an_unreachable_scheduler_is_one_line(folder, tmp_path, capsys):
    import dask
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        rc, err = run_cli(["batch", str(folder), "-o", str(tmp_path / "s"), "--scheduler",
                           f"tcp://127.0.0.1:{port}", *ARGS], capsys)
    assert rc == 2 and "cannot reach a Dask scheduler" in err
    assert len(err.strip().splitlines()) == 1


def test_workers_share_compiled_programs_through_the_store(tmp_path, capsys):
    """0.2 workers were fresh processes that compiled every kernel for every mesh; now the
    programs of a size bucket are compiled once and kept in STORE/jax-cache, so a re-run (a
    fresh worker) compiles nothing new."""
    d = tmp_path / "meshes"
    d.mkdir()
    for m in (shapes.icosphere(2), shapes.torus(12, 6)):  # different sizes, one bucket
        write_obj(m, d / f"{m.name}.obj")
    store = tmp_path / "store"

    def cached():
        return sorted(p.name for p in (store / workers.COMPILE_CACHE).rglob("*") if p.is_file())

    rc, _ = run_cli(["batch", str(d), "-o", str(store), "--workers", "1", *ARGS], capsys)
    assert rc == 0 and cached()
    first = cached()
    (store / st.INDEX).unlink()
    for p in (store / "entries").rglob("*.npz"):
        p.unlink()
    rc, err = run_cli(["batch", str(d), "-o", str(store), "--workers", "1", *ARGS], capsys)
    assert rc == 0 and "2 done" in err
    assert cached() == first
    # opted out, or in this process (whose JAX configuration is the user's): no cache
    for extra in (["--no-compile-cache"], ["--workers", "0"]):
        out = tmp_path / f"s{len(extra)}"
        rc, _ = run_cli(["batch", str(d), "-o", str(out), "--workers", "0", *extra, *ARGS],
                        capsys)
        assert rc == 0 and not (out / workers.COMPILE_CACHE).exists()
