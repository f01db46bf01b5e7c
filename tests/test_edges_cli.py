"""Issue 27, items 9, 12 and 13 (options): the command line refuses in one line, exit 2."""

from __future__ import annotations

import numpy as np
import pytest

import jghks
from jghks.cli.main import main
from jghks.mesh.shapes import icosphere


def _errors(err: str) -> list[str]:
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.startswith("jghks:")]


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = jghks.compute_signatures(icosphere(1), k=8, ts=4)
    path = tmp_path_factory.mktemp("r") / "r.npz"
    np.savez(path, **out)
    return path, dict(np.load(path))


# ------------------------------------------------------------------ item 9: no display
def test_view_without_display(result, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.chdir(tmp_path)
    assert main(["view", str(result[0])]) == 2
    (line,) = _errors(capsys.readouterr().err)
    assert "display" in line and "jghks render" in line and "internal error" not in line
    assert not any(tmp_path.iterdir())  # no imgui.ini / .polyscope.ini


# ------------------------------------------------------------------ item 12: inconsistent npz
def _broken(result):
    data = result[1]
    v, f = len(data["verts"]), len(data["faces"])
    yield "short hks", {"hks_scaled": data["hks_scaled"][:, : v // 2]}
    yield "float faces", {"faces": data["faces"].astype(float) + 0.5}
    yield "faces out of range", {"faces": data["faces"] + v}
    yield "negative faces", {"faces": data["faces"] - 1}
    yield "2-D verts", {"verts": data["verts"][:, :2]}
    yield "empty ts", {"ts": data["ts"][:0], "hks_ts": data["hks_ts"][:0]}
    yield "short face arrays", {"ghks_smaller_normalized": data["ghks_smaller_normalized"][:, :f - 3]}
    yield "faces 1-D", {"faces": data["faces"].ravel()}
    yield "nan ts", {"ts": data["ts"] * np.nan}




@pytest.mark.parametrize("case", range(9))
@pytest.mark.parametrize("command", ["render", "view"])
def test_inconsistent_result_refused(result, tmp_path, monkeypatch, capsys, case, command):
    monkeypatch.setenv("DISPLAY", ":0")  # view must refuse the file before any window
    what, change = list(_broken(result))[case]
    path = tmp_path / "x.npz"
    np.savez(path, **{**result[1], **change})
    argv = [command, str(path)] + (["-o", str(tmp_path / "x.png")] if command == "render" else
                                   ["--backend", "openGL_mock", "--frames", "1"])
    assert main(argv) == 2, what
    (line,) = _errors(capsys.readouterr().err)
    assert "x.npz is not a consistent jghks result (" in line, (what, line)
