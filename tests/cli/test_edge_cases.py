"""Options and inconsistent inputs: the command line refuses in one line, exit 2."""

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
    out = jghks.compute_signatures(icosphere(1), k=8, n_times=4)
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


# ------------------------------------------------------------------ item 13: options, words
@pytest.mark.parametrize("argv", [
    ["render", "R", "-o", "x.png", "--panels", "0"],
    ["render", "R", "-o", "x.png", "--panels", "-2"],
    ["render", "R", "-o", "x.png", "--azimuth", "nan"],
    ["render", "R", "-o", "x.png", "--elevation", "inf"],
    ["compute", "M", "-o", "x.npz", "--quality-time", "nan"],
    ["compute", "M", "-o", "x.npz", "--quality-time", "-3"],
    ["compute", "M", "-o", "x.npz", "--quality-time", "0"],
])
def test_bad_numbers_refused_by_the_parser(result, tmp_path, capsys, argv):
    mesh = tmp_path / "m.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    argv = [str(result[0]) if a == "R" else str(mesh) if a == "M" else
            str(tmp_path / a) if a.startswith("x.") else a for a in argv]
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "error:" in err and not (tmp_path / "x.png").exists()


def test_memory_limit_refusal_names_the_limit():
    from jghks.api import resources

    with pytest.raises(ValueError) as info:
        resources.check_fits(10**6, 3 * 10**6, 2 * 10**6, 100, 100, limit=2**20)
    msg = str(info.value)
    assert "limit" in msg and "available" not in msg


@pytest.mark.parametrize("text, want", [
    ("Merge coincident vertices first: jghks.load_mesh(path, repair=True), or trimesh's",
     "Merge coincident vertices first: --repair, or trimesh's"),
    ("keep one of the 2 components (largest_component(), --largest-component)",
     "keep one of the 2 components (--largest-component)"),
    ("fix it: jghks.load_mesh(path, repair=True) (on the command line: --repair).",
     "fix it: --repair."),
    ("use hodge0='mixed' or bc1='relative'", "use --hodge0 mixed or --bc1 relative"),
])
def test_cli_words_do_not_garble(text, want):
    from jghks.cli.messages import cli_words

    assert cli_words(text) == want


def test_cli_hks_only_k1_exits_2(tmp_path, capsys):
    path = tmp_path / "sphere.obj"
    _write_obj(path)
    code = main(["compute", str(path), "-k", "1", "--hks-only", "-o", str(tmp_path / "k1.npz")])
    err = capsys.readouterr().err
    assert code == 2
    errors = [line for line in err.splitlines() if line.startswith("jghks:")]
    assert "Traceback" not in err and len(errors) == 1 and "beta0" in errors[0]
    assert not (tmp_path / "k1.npz").exists()


def test_cli_k1_without_hks_only_names_beta0(tmp_path, capsys):
    path = tmp_path / "sphere.obj"
    _write_obj(path)
    code = main(["compute", str(path), "-k", "1", "-o", str(tmp_path / "k1.npz")])
    err = capsys.readouterr().err
    assert code == 2 and "beta0" in err and "time scales must be positive" not in err


def _write_obj(path):
    m = icosphere(1)
    lines = [f"v {x} {y} {z}" for x, y, z in m.verts] + [f"f {a+1} {b+1} {c+1}"
                                                          for a, b, c in m.faces]
    path.write_text("\n".join(lines) + "\n")
