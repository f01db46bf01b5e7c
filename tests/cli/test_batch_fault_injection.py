"""Fault injection for `jghks batch`.

Rounds of a batch over a folder of tori, two of them edited before each round (so that every
round has work), each round ended by ``kill -9`` at a random moment (of the main process, or of a
worker and then maybe of the main process), then one plain re-run. After every
round: no process of the batch outlives its main process, and every entry the index records as
done is still there with the bytes it was written with (nothing done is lost). After the re-run:
every mesh is done, verified, readable and of the file as it is now, and no temporary is left.

Marked ``fuzz``: 3 rounds in the suite by default, 40 with ``JGHKS_FULL_FUZZ=1`` (the closing
long run of this kind was done once); ``JGHKS_FAULT_ROUNDS`` sets any number,
``JGHKS_FAULT_SEED`` the random moments.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from helpers import alive, children, fuzz_size, gone

import jghks
from jghks.cli import main as cli
from jghks.files import store as st
from jghks.mesh import shapes

ROOT = Path(__file__).resolve().parents[2]
ARGS = ["-k", "8", "--times", "6", "--no-progress"]
pytestmark = pytest.mark.fuzz
ROUNDS = fuzz_size(3, 40, "JGHKS_FAULT_ROUNDS")
SEED = int(os.environ.get("JGHKS_FAULT_SEED", "20261215"))


def _start(folder: Path, store: Path, workers: int) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.Popen(
        [sys.executable, "-m", "jghks", "batch", str(folder), "-o", str(store),
         "--workers", str(workers), *ARGS],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True)


def _descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        for child in children(todo.pop()):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def _watch(proc: subprocess.Popen, seconds: float, seen: set[int]) -> None:
    """Wait up to ``seconds`` for ``proc``, noting every process below it on the way."""
    end = time.monotonic() + seconds
    while time.monotonic() < end and proc.poll() is None:
        seen |= _descendants(proc.pid)
        time.sleep(0.05)


def _done_and_intact(store: Path, folder: Path) -> dict[str, str]:
    """name -> entry SHA-256 of every entry the index says is done, each checked on disk, and
    of the mesh file as it is now (an edited mesh's old entry is intact but due for a redo)."""
    if not (store / st.INDEX).exists():
        return {}
    out = {}
    for name, record in jghks.list_signatures(store).items():
        if record["status"] == "done":
            path = st.entry_path(store, name)
            assert st.entry_intact(path, record), f"{name}: recorded as done, damaged on disk"
            if record["file_sha256"] == st.file_sha256(folder / f"{name}.obj"):
                out[name] = record["entry_sha256"]
    return out


def _write_torus(folder: Path, i: int, version: int) -> None:
    """Torus ``i`` (~0.2 s to compute, one size bucket), its vertices moved by ``version``."""
    m = shapes.torus(36 + 2 * i, 18)
    verts = m.verts * (1.0 + 0.01 * version)
    trimesh.Trimesh(verts, m.faces, process=False).export(folder / f"t{i}.obj")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_kill_9_at_random_moments_then_a_rerun_loses_nothing(tmp_path, capsys):
    rng = random.Random(SEED)
    folder = tmp_path / "meshes"
    folder.mkdir()
    n = 6
    for i in range(n):
        _write_torus(folder, i, version=0)
    store = tmp_path / "store"
    done: dict[str, str] = {}
    log = []
    for r in range(ROUNDS):
        edited = set(rng.sample(range(n), 2) if r else [])  # work for every round: new content
        for i in edited:
            _write_torus(folder, i, version=r)
        done = {k: h for k, h in done.items() if int(k[1:]) not in edited}
        workers = rng.choice([1, 2])
        proc = _start(folder, store, workers)
        seen: set[int] = set()
        try:
            _watch(proc, rng.uniform(0.3, 5.0), seen)
            target = "main"
            pool = sorted(_descendants(proc.pid))
            if proc.poll() is None and pool and rng.random() < 0.5:
                target = f"worker of {len(pool)}"
                os.kill(rng.choice(pool), signal.SIGKILL)
                _watch(proc, rng.uniform(0.0, 4.0), seen)
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGKILL)
            else:
                target += " (the run had ended)"
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
        log.append(f"round {r}: workers={workers}, killed {target}, rc={proc.returncode}")
        survivors = {p: Path(f"/proc/{p}/cmdline").read_bytes()[:300] for p in seen if alive(p)}
        assert gone(seen, 10), f"{log[-1]}: processes outlived the batch: " \
                               f"{survivors} {[p for p in seen if alive(p)]}"
        now = _done_and_intact(store, folder)
        lost = {k for k, h in done.items() if now.get(k) != h}
        assert not lost, f"{log[-1]}: entries done before were lost or changed: {lost}"
        done = now
    rc = cli.main(["batch", str(folder), "-o", str(store), "--workers", "0", *ARGS])
    err = capsys.readouterr().err
    assert rc == 0 and "0 failed" in err, (log, err)
    final = _done_and_intact(store, folder)
    assert sorted(final) == [f"t{i}" for i in range(n)], (log, err)
    assert all(final[k] == h for k, h in done.items())  # nothing done was computed again
    for name in final:  # each entry is of the file as it is now, not of an edited-away one
        data = jghks.load_signatures(store, name, keys=["ghks_trace", "hks", "verts"])
        assert np.all(np.isfinite(data["ghks_trace"])) and np.all(np.isfinite(data["hks"]))
        np.testing.assert_allclose(data["verts"], jghks.load_mesh(folder / f"{name}.obj").verts)
    assert not list(store.rglob(".jghks-*")), "a temporary was left behind"
    print("\n".join(log))
