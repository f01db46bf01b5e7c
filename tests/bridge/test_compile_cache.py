"""`jghks.enable_compile_cache`, the command line's persistent JAX compilation
cache for Python users, opt-in. Each process here is a fresh one (JAX opens its cache once per
process); the evidence is JAX's own monitoring events and the cache files, never a timing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import jghks

SCRIPT = """
import collections, json, sys
import jax
events = collections.Counter()
jax.monitoring.register_event_listener(lambda name, **kw: events.update([name]))
import jghks
from jghks.mesh import shapes
before = jax.config.jax_compilation_cache_dir
arg = sys.argv[1]
folder = None if arg == "-" else jghks.enable_compile_cache(None if arg == "default" else arg)
jghks.compute_signatures(shapes.square(4), k=4, n_times=3)
print(json.dumps({"before": before, "folder": folder,
                  "after": jax.config.jax_compilation_cache_dir,
                  "hits": events["/jax/compilation_cache/cache_hits"],
                  "misses": events["/jax/compilation_cache/cache_misses"]}))
"""


def _environ(**env) -> dict:
    """This environment without JAX's own cache settings, with ``env`` and this checkout."""
    environ = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    environ.update(env)
    root = str(Path(jghks.__file__).resolve().parents[1])
    environ["PYTHONPATH"] = os.pathsep.join([root, environ.get("PYTHONPATH", "")])
    return environ


def _fresh_process(arg: str, **env) -> dict:
    out = subprocess.run([sys.executable, "-c", SCRIPT, arg], capture_output=True, text=True,
                         env=_environ(**env), timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _entries(folder: Path) -> dict[str, bytes]:
    """The compiled programs in a cache folder (JAX's ``-atime`` companions change on a hit)."""
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.name.endswith("-cache")}


def test_a_second_process_loads_what_the_first_compiled(tmp_path):
    folder = tmp_path / "cache"
    # the first process: the default folder ($JGHKS_COMPILE_CACHE), empty, is filled
    first = _fresh_process("default", JGHKS_COMPILE_CACHE=str(folder))
    assert first["before"] is None  # importing jghks set nothing
    assert first["folder"] == first["after"] == str(folder)
    assert first["misses"] >= 1 and first["hits"] == 0, first
    written = _entries(folder)
    assert len(written) == first["misses"]
    # the second: the same folder named explicitly; every program loaded, nothing compiled
    second = _fresh_process(str(folder))
    assert second["folder"] == str(folder)
    assert second["hits"] == first["misses"] and second["misses"] == 0, second
    assert _entries(folder) == written


def test_the_cache_is_off_unless_asked_for(tmp_path):
    """Without the call JAX's configuration is untouched (no folder, no event of a cache
    miss or hit); `JGHKS_COMPILE_CACHE=off` makes the call a no-op that says so (None)."""
    plain = _fresh_process("-")
    assert plain["before"] is None and plain["after"] is None
    assert plain["hits"] == plain["misses"] == 0
    off = _fresh_process("default", JGHKS_COMPILE_CACHE="off")
    assert off["folder"] is None and off["after"] is None and off["misses"] == 0


def test_a_folder_that_cannot_be_written_is_refused(tmp_path):
    import jax

    blocker = tmp_path / "file"
    blocker.write_text("")
    before = jax.config.jax_compilation_cache_dir
    with pytest.raises(OSError, match="cannot be created or written"):
        jghks.enable_compile_cache(blocker / "cache")
    assert jax.config.jax_compilation_cache_dir == before


def test_the_docs_example_runs_and_fills_the_folder(tmp_path):
    """docs/compile_cache.md's python block, as a user runs it (a fresh process)."""
    import re

    doc = (Path(__file__).resolve().parents[2] / "docs" / "compile_cache.md").read_text()
    code = re.search(r"```python\n(.*?)```", doc, flags=re.S).group(1)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=_environ(JGHKS_COMPILE_CACHE=str(tmp_path / "cache")),
                         timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split()[0] == str(tmp_path / "cache")
    assert _entries(tmp_path / "cache")
