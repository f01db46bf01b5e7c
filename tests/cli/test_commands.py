"""The jghks command: compute, render, demo, spectra; one-line errors; atomic output."""

import json
import os

import numpy as np
import pytest

import jghks
from jghks.options import OUTPUT_KEYS
from jghks.cli import main as cli, render as figures
from helpers import DATA, run_cli, run_cli_process

SPHERE = str(DATA / "sphere.obj")
CUBE = str(DATA / "cube_no_bottom.obj")


@pytest.fixture(scope="module")
def computed(tmp_path_factory):
    out = tmp_path_factory.mktemp("compute")
    npz, ply, png = out / "s.npz", out / "s.ply", out / "s.png"
    assert cli.main([ "compute", SPHERE, "-o", str(npz), "-k", "30", "--times", "12",
                      "--ply", str(ply), "--png", str(png)]) == 0
    return npz, ply, png


def test_compute_writes_every_documented_key(computed, tmp_path):
    """The file holds the primary arrays (float32 big arrays, no derived ones);
    every documented key follows from them (jghks.files.contents.complete), and `--keys all`
    writes them all."""
    from jghks.files import contents as results

    npz, _, _ = computed
    mesh = jghks.load_mesh(SPHERE)
    with np.load(npz) as data:
        assert set(data.files) == set(results.PRIMARY)
        assert data["hks_scaled"].dtype == np.float32 and data["evals1"].dtype == np.float64
        full = results.complete({k: data[k] for k in data.files}, results.ALL)
    documented = {k.replace("<inv>", inv) for k in OUTPUT_KEYS
                  for inv in ("smaller", "larger", "trace", "det")}
    assert documented == set(full) == set(results.ALL)
    assert full["hks"].shape == (12, mesh.n_verts)
    assert full["ghks_trace"].shape == (12, mesh.n_faces)
    assert full["ghks_det_vertex"].shape == (12, mesh.n_verts)
    meta = json.loads(str(full["metadata"]))
    assert meta["mesh"]["sha256"] == jghks.api.compute.mesh_hash(mesh)
    assert meta["parameters"]["k"] == 30 and meta["spectrum1"]["hodge0"] == "mixed"
    assert {"numpy", "scipy", "jax", "jghks"} <= set(meta)
    assert np.all(np.isfinite(full["hks"])) and full["evals1"].min() > 0
    everything = tmp_path / "all.npz"
    assert cli.main(["compute", SPHERE, "-o", str(everything), "-k", "30", "--times", "12",
                     "--keys", "all", "--float64"]) == 0
    with np.load(everything) as data:
        assert set(data.files) == set(results.ALL)
        for key in results.ALL:  # derived from the float32 file: float32 round-off
            if key != "metadata":
                want = data[key]
                np.testing.assert_allclose(full[key], want, rtol=0,
                                           atol=3e-7 * max(abs(want).max(), 1e-300))
        np.testing.assert_allclose(data["ghks_trace"],
                                   data["ghks_smaller"] + data["ghks_larger"], rtol=1e-10)


def test_explicit_time_scales(tmp_path):
    npz = tmp_path / "c.npz"
    assert cli.main(["compute", CUBE, "-o", str(npz), "-k", "10", "--ts", "0.5,0.05,2"]) == 0
    with np.load(npz) as data:
        np.testing.assert_allclose(data["ts"], [0.05, 0.5, 2])


def test_ply_is_readable(computed):
    """The PLY read back by plyfile (an independent reader) and by jghks itself: the mesh, the
    signatures as vertex and face properties, the quality."""
    plyfile = pytest.importorskip("plyfile")
    _, ply, _ = computed
    mesh = jghks.load_mesh(SPHERE)
    data = plyfile.PlyData.read(str(ply))
    v, f = data["vertex"].data, data["face"].data
    assert len(v) == mesh.n_verts and "hks_scaled_0" in v.dtype.names
    assert "ghks_trace_vertex_0" in v.dtype.names and "ghks_trace_normalized_0" in f.dtype.names
    np.testing.assert_allclose(np.stack([v["x"], v["y"], v["z"]], 1), mesh.verts,
                               rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(np.stack(f["vertex_indices"]), mesh.faces)
    assert np.all(np.isfinite(v["quality"])) and v["red"].dtype == np.uint8
    np.testing.assert_array_equal(jghks.load_mesh(ply).faces, mesh.faces)


def test_png_is_written_and_render_reads_the_npz(computed, tmp_path):
    npz, _, png = computed
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = tmp_path / "r.png"
    assert cli.main(["render", str(npz), "-o", str(out), "--rows", "smaller,larger,hks",
                     "--panels", "3", "--scale", "row"]) == 0
    assert out.stat().st_size > 10_000


@pytest.mark.parametrize(
    "args, message",
    [
        (["compute", "missing.obj", "-o", "x.npz"], "no such file"),
        (["compute", SPHERE, "-o", "nofolder/x.npz"], "does not exist"),
        (["compute", SPHERE, "-o", "x.txt"], "must end in .npz"),
        (["compute", SPHERE, "-o", "x.npz", "-k", "0"], "-k must be at least 1"),
        (["compute", SPHERE, "-o", "x.npz", "--ts", "0,1"], "positive"),
        (["compute", SPHERE, "-o", "x.npz", "--times", "1.0"], "--times is a count"),
        (["render", "missing.npz", "-o", "x.png"], "not a readable"),
        (["spectra", str(DATA / "CREDITS.txt")], "unsupported format"),
    ],
)
def test_errors_are_one_line_without_traceback(tmp_path, args, message):
    res = run_cli(*args, cwd=tmp_path)
    assert res.returncode != 0
    assert "Traceback" not in res.stderr
    assert message in res.stderr
    errors = [line for line in res.stderr.splitlines() if "error" in line]
    assert len(errors) == 1
    assert not list(tmp_path.iterdir())  # nothing written


def test_refused_mesh_is_one_line(tmp_path):
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 5 5 5\nf 1 2 3\n")
    res = run_cli("compute", str(bad), "-o", str(tmp_path / "o.npz"))
    assert res.returncode == 2 and "referenced by no face" in res.stderr
    assert "Traceback" not in res.stderr and not (tmp_path / "o.npz").exists()


def test_failed_write_leaves_no_file(tmp_path, monkeypatch):
    target = tmp_path / "out.npz"

    real = np.lib.format.write_array
    calls = []

    def broken(fh, array, **kw):  # the first array is written, Ctrl-C arrives at the second
        calls.append(1)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return real(fh, array, **kw)

    monkeypatch.setattr(np.lib.format, "write_array", broken)
    code = cli.main(["compute", CUBE, "-o", str(target), "-k", "5", "--times", "3"])
    assert code == 130
    assert list(tmp_path.iterdir()) == []  # neither the target nor the temporary file
    assert len(calls) == 2  # interrupted mid-file, after one array was on disk


def test_existing_output_survives_a_failure(tmp_path, monkeypatch):
    target = tmp_path / "keep.png"
    target.write_bytes(b"old")
    tmp, commit, discard = figures.atomic_path(target, ".png")
    with open(tmp, "wb") as fh:
        fh.write(b"partial")
    discard()
    assert target.read_bytes() == b"old" and not os.path.exists(tmp)


def test_demo_writes_figures_and_names_its_folder(tmp_path):
    # the README's main job, as a process of its own (the smoke test of `jghks demo`)
    res = run_cli_process("demo", "--out", str(tmp_path / "demo"), "-k", "40", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    last = res.stdout.strip().splitlines()[-1]
    assert str(tmp_path / "demo") in last
    names = sorted(p.name for p in (tmp_path / "demo").iterdir())
    assert names == ["hand_lowres.npz", "hand_lowres.png", "spot_low_resolution.npz",
                     "spot_low_resolution.png"]


def test_subcommands_run_as_processes(tmp_path):
    """One fresh process per subcommand family (the in-process tests call cli.main): the
    entry point, its imports and its exit codes as a user's shell sees them."""
    res = run_cli_process("check", CUBE)
    assert res.returncode == 0 and "usable as it is" in res.stdout, res.stderr
    res = run_cli_process("spectra", CUBE, "-k", "5")
    assert res.returncode == 0 and "zero eigenvalues: 0 (beta1: 0)" in res.stdout, res.stderr
    npz = tmp_path / "c.npz"
    res = run_cli_process("compute", CUBE, "-o", npz, "-k", "6", "--times", "3")
    assert res.returncode == 0 and npz.exists(), res.stderr
    res = run_cli_process("render", npz, "-o", tmp_path / "c.png", "--panels", "2")
    assert res.returncode == 0 and (tmp_path / "c.png").stat().st_size > 1000, res.stderr
    # the program ends itself (cli._exit, no interpreter teardown): codes and output intact
    res = run_cli_process("compute", tmp_path / "missing.obj", "-o", tmp_path / "m.npz")
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "no such file" in res.stderr


def test_version():
    res = run_cli("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"jghks {jghks.__version__}"
    import importlib.metadata

    assert importlib.metadata.version("jghks") == jghks.__version__  # pyproject reads _version


def test_spectra_command_reports_beta1():
    res = run_cli("spectra", str(DATA / "torus.obj"), "-k", "6")
    assert res.returncode == 0, res.stderr
    assert "zero eigenvalues: 2 (beta1: 2)" in res.stdout


def test_console_script_entry_point_is_declared():
    text = (DATA.parents[1] / "pyproject.toml").read_text()
    assert 'jghks = "jghks.cli.main:main"' in text


def test_too_few_eigenpairs_for_the_time_scale_rule(tmp_path):
    res = run_cli("compute", str(DATA / "torus.obj"), "-o", str(tmp_path / "t.npz"), "-k", "2")
    assert res.returncode == 2 and "all 2 Delta1 eigenvalues are zero" in res.stderr
    assert not (tmp_path / "t.npz").exists()


def test_the_program_keeps_compiled_programs_in_its_cache_and_survives_a_damaged_one(
        tmp_path, monkeypatch):
    """`jghks compute` compiled the bucket's programs in every fresh process (0.5-3 s). Run as
    the program it now keeps them in JGHKS_COMPILE_CACHE (default ~/.cache/jghks/jax-cache):
    a second run adds no entry and gives the same file, a damaged entry costs a compile and
    never a wrong number, `off` writes nothing, and `cli.main([...])` called from Python leaves
    the calling process's JAX configuration alone."""
    import jax

    cache = tmp_path / "cache"
    monkeypatch.setenv("JGHKS_COMPILE_CACHE", str(cache))
    args = ["compute", SPHERE, "-k", "12", "--times", "6"]

    def entries():
        return sorted(p.name for p in cache.iterdir() if p.name.endswith("-cache"))

    def arrays(path):
        with np.load(path) as data:
            return {k: data[k] for k in data.files if k != "metadata"}

    first = run_cli_process(*args, "-o", tmp_path / "a.npz")
    assert first.returncode == 0, first.stderr
    made = entries()
    assert any(name.startswith("jit_all_signatures") for name in made), made
    second = run_cli_process(*args, "-o", tmp_path / "b.npz")
    assert second.returncode == 0 and entries() == made
    want = arrays(tmp_path / "a.npz")
    for key, value in arrays(tmp_path / "b.npz").items():
        np.testing.assert_array_equal(value, want[key])
    for name in made:  # damaged entries: a miss and a fresh compile, the same numbers
        (cache / name).write_bytes(b"not a compiled program")
    third = run_cli_process(*args, "-o", tmp_path / "c.npz")
    assert third.returncode == 0, third.stderr
    for key, value in arrays(tmp_path / "c.npz").items():
        np.testing.assert_array_equal(value, want[key])
    off = tmp_path / "off"
    monkeypatch.setenv("JGHKS_COMPILE_CACHE", "off")
    monkeypatch.setenv("XDG_CACHE_HOME", str(off))
    assert run_cli_process(*args, "-o", tmp_path / "d.npz").returncode == 0
    assert not off.exists()
    before = jax.config.jax_compilation_cache_dir
    monkeypatch.setenv("JGHKS_COMPILE_CACHE", str(tmp_path / "in-process"))
    assert run_cli(*args, "-o", tmp_path / "e.npz").returncode == 0
    assert jax.config.jax_compilation_cache_dir == before
    assert not (tmp_path / "in-process").exists()


def test_the_compile_cache_steps_aside_when_it_cannot_be_used(tmp_path, monkeypatch):
    """`off`, a folder that cannot be created, a read-only folder (JAX would have warned at
    every compile): no cache and nothing set for JAX; a user's own JAX_COMPILATION_CACHE_DIR
    wins, and XDG_CACHE_HOME is where the default lives."""
    from jghks.cli import compile_cache

    assert compile_cache.configure_environment({"JGHKS_COMPILE_CACHE": "off"}) is None
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    env = {"JGHKS_COMPILE_CACHE": str(blocker / "cache")}  # under a file: cannot be made
    assert compile_cache.configure_environment(env) is None and len(env) == 1
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p) == str(locked)
                        else real_access(p, mode))  # read-only even for root (CI runs as root)
    env = {"JGHKS_COMPILE_CACHE": str(locked)}
    assert compile_cache.configure_environment(env) is None and len(env) == 1
    env = {"JGHKS_COMPILE_CACHE": str(tmp_path / "c"), "JAX_COMPILATION_CACHE_DIR": "/mine"}
    assert compile_cache.configure_environment(env) == "/mine"
    env = {"XDG_CACHE_HOME": str(tmp_path / "xdg")}
    assert compile_cache.configure_environment(env) == str(tmp_path / "xdg" / "jghks" /
                                                           "jax-cache")
    assert env["JAX_COMPILATION_CACHE_DIR"] == str(tmp_path / "xdg" / "jghks" / "jax-cache")
    assert env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "0"
