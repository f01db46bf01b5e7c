"""Every code block of README.md and docs/*.md runs: each ```python block in a fresh interpreter
(cwd a temporary folder, the checkout's jghks), and the cheap ```sh lines (``jghks ... --help``).
A block that cannot run says why in an HTML comment on the line before it, which the test shows
as its skip reason: ``<!-- not run: needs a display -->``."""

from __future__ import annotations

import dataclasses
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import jghks
import jghks.mesh.shapes as shapes

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
NOT_RUN = re.compile(r"<!--\s*not run:\s*(.*?)\s*-->")


@dataclasses.dataclass(frozen=True)
class Block:
    doc: str
    line: int  # of the opening fence
    lang: str
    code: str
    not_run: str | None  # the reason given in a <!-- not run: ... --> comment before it

    @property
    def id(self) -> str:
        return f"{self.doc}:{self.line}"


def code_blocks(paths=DOCS) -> list[Block]:
    """The fenced blocks of the documents, with the reason not to run them where one is given."""
    out = []
    for path in paths:
        lines = path.read_text().splitlines()
        i = 0
        while i < len(lines):
            fence = re.match(r"^```(\w*)\s*$", lines[i])
            if not fence:
                i += 1
                continue
            end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("```"))
            before = next((x for x in reversed(lines[:i]) if x.strip()), "")
            reason = NOT_RUN.search(before)
            out.append(Block(str(path.relative_to(ROOT)), i + 1, fence.group(1),
                             "\n".join(lines[i + 1:end]) + "\n",
                             reason.group(1) if reason else None))
            i = end + 1
    return out


PYTHON = [b for b in code_blocks() if b.lang == "python"]
#: the cheap command lines of the shell blocks: help texts
COMMANDS = [(b, line) for b in code_blocks() if b.lang in ("sh", "bash", "console")
            for line in b.code.splitlines()
            if line.strip().startswith("jghks ") and shlex.split(line, comments=True)[-1] == "--help"]


def _env() -> dict[str, str]:
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def test_the_documents_have_python_blocks_and_every_skip_says_why():
    assert len(PYTHON) >= 7, [b.id for b in PYTHON]
    assert all(b.not_run is None or b.not_run.strip() for b in PYTHON)
    assert COMMANDS, "no `jghks ... --help` line in the shell blocks"


@pytest.mark.parametrize("block", PYTHON, ids=[b.id for b in PYTHON])
def test_python_block_runs(block, tmp_path):
    if block.not_run is not None:
        pytest.skip(f"not run: {block.not_run}")
    out = subprocess.run([sys.executable, "-c", block.code], cwd=tmp_path, env=_env(),
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, f"{block.id} failed:\n{block.code}\n{out.stderr[-3000:]}"


@pytest.mark.parametrize("block, line", COMMANDS, ids=[f"{b.id}:{ln.split('#')[0].strip()}"
                                                      for b, ln in COMMANDS])
def test_shell_help_lines_run(block, line, tmp_path):
    argv = shlex.split(line, comments=True)
    out = subprocess.run([sys.executable, "-m", "jghks", *argv[1:]], cwd=tmp_path, env=_env(),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip(), (line, out.stderr[-2000:])


# float64 references: the README's JAX example in this process, in float64 as it asks
@pytest.mark.usefixtures("float64")
def test_readme_jax_example_runs():
    """The README's JAX example, executed as written on a small mesh."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    block = next(b for b in blocks if "jghks.ghks(" in b)
    mesh = shapes.icosphere(2)
    ns = {"jghks": jghks, "mesh": mesh, "spec0": jghks.spectrum0(mesh, 20),
          "spec1": jghks.spectrum1(mesh, 20)}
    try:
        exec(block, ns)
    finally:  # the example switches float64 on globally, as a user may; the suite must not
        jax.config.update("jax_enable_x64", False)
    assert ns["g"].shape == (20,) and np.all(np.isfinite(ns["g"]))
    assert ns["inv"].trace.shape == (100, mesh.n_faces)
