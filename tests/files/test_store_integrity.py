"""The batch store never trusts what it did not write: a link in place of the lock, an
index of the wrong shape, a damaged entry (recomputed, never fatal)."""

from __future__ import annotations
import numpy as np
from helpers import run_cli, tiny_folder
import jghks


def _inside_array(path, member: str) -> int:
    """A byte offset in the middle of ``member``'s data in the uncompressed .npz ``path`` (the
    middle of the file can be a zip header field that no reader checks, such as a time)."""
    import zipfile

    with zipfile.ZipFile(path) as z:
        info = z.getinfo(member)
    data_start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    return data_start + info.compress_size // 2


BATCH = ["-k", "6", "--times", "4", "--no-progress", "--workers", "0"]


def test_a_link_in_place_of_the_lock_is_never_followed(tmp_path):
    """Item 5: STORE/.lock was opened with mode "w", following symlinks: a link there made
    the next batch truncate its target."""
    d = tiny_folder(tmp_path)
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
    d = tiny_folder(tmp_path)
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
    d = tiny_folder(tmp_path)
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
