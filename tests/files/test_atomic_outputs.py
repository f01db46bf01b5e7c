"""Outputs are written atomically (the CLI's promise): the umask's mode, no half-written
file after a failure, temporaries of a killed run removed by the next."""

from __future__ import annotations
import numpy as np
from helpers import DATA, run_cli


SPHERE = str(DATA / "sphere.obj")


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
