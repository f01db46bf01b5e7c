"""The compile caches (``STORE/jax-cache``, the user cache) under attack.
JAX wrote ``<key>-atime`` through a planted link (truncating the victim to 8 bytes), kept
damaged entries (a warning and a compile on every run; two swapped entries failed every run
inside XLA, naming no cache), stopped caching for good at a foreign ``*-cache`` file and
waited 10 s per access on a held lock. Each case runs the CLI as a process on a cache folder
of its own (``JGHKS_COMPILE_CACHE``)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

import jghks

MESH = Path(jghks.__file__).parent / "data" / "hand_lowres.obj"


def _run(folder: Path, tmp_path: Path) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    environ["JGHKS_COMPILE_CACHE"] = str(folder)
    root = str(Path(jghks.__file__).resolve().parents[1])
    environ["PYTHONPATH"] = os.pathsep.join([root, environ.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "jghks", "compute", str(MESH), "-k", "10",
                           "--times", "4", "-o", str(tmp_path / "r.npz")], capture_output=True,
                          text=True, env=environ, timeout=300, check=False)


def _entries(folder: Path) -> dict[str, Path]:
    return {p.name: p for p in folder.iterdir() if p.name.endswith("-cache")}


@pytest.fixture
def filled(tmp_path):
    """A cache folder that two runs filled (the second loads what the first wrote)."""
    folder = tmp_path / "cache"
    for _ in range(2):
        out = _run(folder, tmp_path)
        assert out.returncode == 0, out.stderr
    assert len(_entries(folder)) >= 2
    return folder


def _swap_smallest_and_largest(folder: Path) -> None:
    """Exchange the bytes of the smallest and the largest cache entry."""
    entries = sorted(_entries(folder).values(), key=lambda p: p.stat().st_size)
    a, b = entries[0], entries[-1]
    data_a, data_b = a.read_bytes(), b.read_bytes()
    a.write_bytes(data_b)
    b.write_bytes(data_a)


def _clean(out):
    assert out.returncode == 0, out.stderr
    assert "Error reading persistent" not in out.stderr and "Error writing" not in out.stderr


def test_links_in_the_cache_are_never_followed(filled, tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious data, not a cache entry\n")
    for atime in [p for p in filled.iterdir() if p.name.endswith("-atime")]:
        atime.unlink()
        atime.symlink_to(victim)
    lock = filled / ".lockfile"
    lock.unlink()
    lock.symlink_to(victim)
    out = _run(filled, tmp_path)
    _clean(out)
    assert victim.read_text() == "precious data, not a cache entry\n"
    assert "link" in out.stderr and len([ln for ln in out.stderr.splitlines()
                                         if "compile cache" in ln]) <= 2
    assert not any(p.is_symlink() for p in filled.iterdir())
    # a folder that is itself a link is not used (its target is left alone)
    alias = tmp_path / "alias"
    alias.symlink_to(filled, target_is_directory=True)
    before = sorted(p.name for p in filled.iterdir())
    out = _run(alias, tmp_path)
    assert out.returncode == 0 and "is a link" in out.stderr, out.stderr
    assert sorted(p.name for p in filled.iterdir()) == before


def test_a_truncated_entry_is_removed_and_the_next_run_is_clean(filled, tmp_path):
    name, path = sorted(_entries(filled).items())[0]
    path.write_bytes(path.read_bytes()[:10])
    out = _run(filled, tmp_path)
    _clean(out)
    assert "damaged" in out.stderr
    assert _entries(filled)[name].stat().st_size > 1000  # compiled and written again
    _clean(again := _run(filled, tmp_path))
    assert "compile cache" not in again.stderr


def test_swapped_entries_are_removed_before_use(filled, tmp_path):
    _swap_smallest_and_largest(filled)
    out = _run(filled, tmp_path)
    _clean(out)
    assert "damaged" in out.stderr
    _clean(_run(filled, tmp_path))


def test_an_error_from_an_unrecorded_swap_names_the_cache_and_heals(filled, tmp_path):
    """Entries swapped behind jghks's record (its manifest gone too): the run fails inside
    XLA, but the message names the cache and the entries it used are removed."""
    (filled / "jghks-entries.json").unlink()
    _swap_smallest_and_largest(filled)
    out = _run(filled, tmp_path)
    if out.returncode != 0:  # XLA failed on the wrong program
        assert out.returncode == 3 and str(filled) in out.stderr, out.stderr
        assert "run again" in out.stderr
    _clean(_run(filled, tmp_path))


def test_foreign_files_do_not_stop_caching(tmp_path):
    folder = tmp_path / "cache"
    folder.mkdir()
    (folder / "foo-cache").write_text("not JAX's")
    (folder / "notes.txt").write_text("left alone")
    out = _run(folder, tmp_path)
    _clean(out)
    assert not (folder / "foo-cache").exists() and (folder / "notes.txt").exists()
    assert len(_entries(folder)) >= 2


def test_a_held_lock_costs_seconds_not_tens(filled, tmp_path):
    import filelock

    start = time.perf_counter()
    _clean(_run(filled, tmp_path))
    plain = time.perf_counter() - start
    with filelock.FileLock(str(filled / ".lockfile")):
        start = time.perf_counter()
        out = _run(filled, tmp_path)
        held = time.perf_counter() - start
    _clean(out)
    assert "locked" in out.stderr
    assert held < plain + 8, (held, plain)  # JAX alone waits 10 s per access


def test_prepare_refuses_a_linked_folder_and_keeps_real_files(tmp_path):
    """In process, no JAX: what every cache user (CLI, batch workers, enable_compile_cache)
    runs before handing a folder to JAX."""
    from jghks.bridge import compile_cache as cc

    real = tmp_path / "real"
    real.mkdir()
    (real / "README").write_text("a user's note")
    alias = tmp_path / "alias"
    alias.symlink_to(real, target_is_directory=True)
    said = []
    assert cc.prepare(str(alias), said.append) is False and "is a link" in said[0]
    assert cc.prepare(str(real), said.append) is True
    assert (real / "README").read_text() == "a user's note"
    assert (real / ".lockfile").is_file() and not (real / ".lockfile").is_symlink()
