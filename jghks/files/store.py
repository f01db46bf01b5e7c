"""The result store of ``jghks batch``: a folder of per-mesh ``.npz`` files and a JSON index.

Layout::

    STORE/
      index.json            what was computed: per name the status, cache key, source, timings,
                            or the failure message (rewritten atomically, by one process only)
      entries/<name>.npz    one mesh's result: exactly the keys of ``jghks compute``
                            (:data:`jghks.api.compute.OUTPUT_KEYS`), plus the cache key in its
                            metadata, so ``jghks render`` reads it as it is
      .lock                 held (flock) by the running batch; a second one refuses to start

Why a folder of ``.npz`` files rather than one zarr or HDF5 store: every mesh has its own number
of vertices and faces, so a chunked array store would hold one group per mesh anyway (no shared
array axis to chunk over); one file per mesh is written by the worker that computed it, in
parallel and with no shared writer (HDF5 has no safe concurrent writes; zarr would add a
dependency for the same layout); each entry is complete or absent (written to a temporary name
and moved into place with ``os.replace``, atomic on POSIX); and an entry is self-describing
(its metadata holds the cache key), so the index can be rebuilt from the entries if it is lost.
The entries are written uncompressed: on signature arrays zlib saves about 6 % of the space and
costs more time than the whole computation (TOSCA cat0, k=50: 6 s against 4 s).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from .atomic import atomic_path

#: Version of the store layout, written into the index.
STORE_FORMAT = "jghks-store/1"
INDEX = "index.json"
ENTRIES = "entries"


def entry_path(store: str | os.PathLike, name: str) -> Path:
    """Where the result of mesh ``name`` lives (``name`` may contain ``/`` for subfolders).

    A name is a relative path inside the store's entries: empty, absolute names and ``.`` or
    ``..`` parts are refused (``"../../other/x"`` read a file outside the store)."""
    check_name(name)
    return Path(store) / ENTRIES / (name + ".npz")


def check_name(name) -> None:
    """ValueError unless ``name`` is an entry name: a non-empty relative path of ``/``-separated
    parts, none of them empty, ``.`` or ``..`` (so that every entry lies inside the store)."""
    parts = name.split("/") if isinstance(name, str) else None
    if (not parts or name.startswith("/") or "\\" in name or "\0" in name
            or any(part in ("", ".", "..") for part in parts)):
        raise ValueError(f"{name!r} is not an entry name: entry names are relative paths inside "
                         "the store, like 'cat0' or 'sub/cat0' (no '..', '.', empty or leading "
                         "'/' parts); list them with jghks.list_signatures(store)")


def options_key(options: dict) -> str:
    """SHA-256 of the computation's options (canonical JSON; arrays as lists)."""
    def plain(v):
        return np.asarray(v).tolist() if isinstance(v, np.ndarray) else v

    text = json.dumps({k: plain(v) for k, v in sorted(options.items())}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def keyed_options(options: dict, prepare: dict) -> dict:
    """The options a cache key is made of: the computation's, plus the preparation of the mesh
    (``repair``, ``largest_component``) where any is on, so that stores written without them
    keep their keys."""
    on = {flag: True for flag, value in prepare.items() if value}
    return {**options, **on} if on else options


def cache_key(mesh_sha256: str, options: dict, version: str) -> str:
    """The key an entry is stored under: mesh content, options and library version.

    The version is part of it so that results of an older jghks are recomputed, not mixed in.
    """
    text = json.dumps([mesh_sha256, options_key(options), version])
    return hashlib.sha256(text.encode()).hexdigest()


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (the cheap first check of a re-run: no parsing)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_entry(store: str | os.PathLike, name: str, result) -> Path:
    """Write one mesh's result atomically: a temporary file beside it, then ``os.replace``
    (its SHA-256, :func:`file_sha256`, goes into the index: :func:`entry_intact`). ``result``:
    a dict of arrays, or (name, array) pairs written as they come
    (:func:`jghks.files.contents.compact_items`)."""
    from .contents import write_npz

    path = entry_path(store, name)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp, commit, discard = atomic_path(path, suffix=".npz")
    try:
        with open(tmp, "wb") as f:
            write_npz(f, result.items() if isinstance(result, dict) else result)
        commit()  # fsync, mode, rename
    finally:
        discard()
    return path


def entry_key(path: str | os.PathLike) -> str | None:
    """The cache key recorded in an entry, or None when the file is missing or unreadable
    (truncated, not a zip, damaged: then it is recomputed, never fatal)."""
    try:
        with np.load(path) as data:  # reads only the metadata member
            return json.loads(str(data["metadata"]))["batch"]["key"]
    except Exception:  # noqa: BLE001 - zipfile.BadZipFile, EOFError, zlib, KeyError, ...
        return None


def entry_intact(path: str | os.PathLike, record: dict) -> bool:
    """Whether the entry file still has the bytes the index recorded (``entry_sha256``);
    a record without a hash (stores written before hashes were recorded) counts as intact when
    its key reads back."""
    want = record.get("entry_sha256")
    try:
        return file_sha256(path) == want if want else entry_key(path) == record.get("key")
    except OSError:
        return False


def read_index(store: str | os.PathLike) -> dict:
    """The store's index (``{"format", "entries": {name: record}}``); empty when absent."""
    path = Path(store) / INDEX
    if not path.exists():
        return {"format": STORE_FORMAT, "entries": {}}
    try:
        index = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: unreadable store index ({exc}); delete it to rebuild it from "
                         "the entries on the next batch run") from exc
    if not isinstance(index, dict) or index.get("format") != STORE_FORMAT:
        what = (f"format {index.get('format')!r}" if isinstance(index, dict)
                else f"a JSON {type(index).__name__}")
        raise ValueError(f"{path}: not a {STORE_FORMAT} index ({what}); delete it to rebuild it "
                         "from the entries on the next batch run")
    entries = index.get("entries")
    if not isinstance(entries, dict) or not all(isinstance(r, dict) for r in entries.values()):
        raise ValueError(f"{path}: its 'entries' must map each name to a record object; delete "
                         "the index to rebuild it from the entries on the next batch run")
    return index


def write_index(store: str | os.PathLike, index: dict) -> None:
    """Rewrite the index atomically (temporary file, fsync, ``os.replace``)."""
    tmp, commit, discard = atomic_path(Path(store) / INDEX, suffix=".json")
    try:
        with open(tmp, "w") as f:
            json.dump(index, f, indent=1, sort_keys=True)
        commit()  # fsync, mode, rename
    finally:
        discard()


def list_signatures(store: str | os.PathLike) -> dict[str, dict]:
    """Every mesh the store's index knows: name -> record (``status`` "done" or "failed",
    ``source``, ``key``, ``seconds``, ``error`` for failures)."""
    store = Path(store)
    if not (store / ENTRIES).is_dir() and not (store / INDEX).exists():
        raise ValueError(f"{store}: not a jghks store (no {INDEX}); write one with `jghks batch`")
    return read_index(store)["entries"]


def load_signatures(store: str | os.PathLike, name: str, keys=None) -> dict:
    """One mesh's result from a ``jghks batch`` store: a dict of numpy arrays (the keys of
    ``jghks compute``, :data:`jghks.api.compute.OUTPUT_KEYS`) with ``"metadata"`` parsed into a
    dict (parameters, library versions, mesh SHA-256, timings, cache key).

    ``keys`` loads only those arrays (an entry of a 5k-vertex mesh at 100 time scales is ~90 MB).
    """
    path = entry_path(store, name)
    if not path.exists():
        names = sorted(n for n, r in list_signatures(store).items() if r["status"] == "done")
        shown = ", ".join(names[:10]) + (" ..." if len(names) > 10 else "")
        raise ValueError(f"{store}: no entry {name!r} (computed: {shown or 'none'})")
    record = read_index(store)["entries"].get(name, {})
    if record.get("status", "done") != "done":  # the file is left from an earlier run
        raise ValueError(
            f"{store}: the index records the last run of {name!r} as {record['status']} "
            f"({record.get('error', 'no message')}); the entry file there is left from an earlier "
            "run with other options or another version, so it is not returned. Re-run `jghks "
            "batch` on this store with the options you want (--retry-failed to recompute).")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: not an .npz entry (not a zip archive: damaged or replaced); "
                         "re-run `jghks batch` on this store to recompute it")
    if record.get("entry_sha256") and file_sha256(path) != record["entry_sha256"]:
        raise ValueError(f"{path}: the entry's bytes differ from what the batch wrote (damaged "
                         "or replaced); re-run `jghks batch` on this store to recompute it")
    try:
        return _read_entry(path, keys)
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - a damaged zip: one clear message
        raise ValueError(f"{path}: unreadable entry ({type(exc).__name__}: {exc}); re-run "
                         "`jghks batch` on this store to recompute it") from None


def _read_entry(path: Path, keys) -> dict:
    """The arrays ``keys`` (None: every key the entry has or can derive), derived ones computed
    from the stored primary arrays (:mod:`jghks.files.contents`)."""
    from . import contents as results

    with np.load(path) as data:
        stored = set(data.files)
        if keys is None:
            keys = [k for k in results.ALL if k in stored or results.derivable(k, stored)]
        wanted = list(dict.fromkeys([*keys, "metadata"]))
        missing = [k for k in wanted if k not in stored and not results.derivable(k, stored)]
        if missing:
            raise ValueError(f"{path}: no array {missing} (has {', '.join(data.files)})")
        need = set().union(*(results.sources(k, stored) for k in wanted))
        out = results.complete({k: data[k] for k in need}, wanted)
    out = {k: out[k] for k in wanted}
    out["metadata"] = json.loads(str(out["metadata"]))
    return out
