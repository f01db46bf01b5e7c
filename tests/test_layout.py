"""The package layout: stages that import only downwards, no cycles, small modules, one
definition per constant, and deprecated 0.1 spellings that still work (with a warning)."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

import jghks
from jghks.mesh import shapes

PACKAGE = Path(jghks.__file__).parent
MAX_LINES = 400

#: What each stage may import (besides itself). The root package and __main__ are the top.
ALLOWED = {
    "base": set(),
    "linalg": {"base"},
    "mesh": {"base"},
    "operators": {"base", "linalg", "mesh"},
    "geodesics": {"base", "linalg", "mesh", "operators"},
    "spectra": {"base", "linalg", "mesh", "operators"},
    "kernels": {"base"},
    "diff": {"base", "linalg", "mesh", "operators", "spectra", "kernels"},
    "fmaps": {"base", "kernels"},
    "matching": {"base", "kernels", "fmaps"},
    "app": {"base", "linalg", "mesh", "operators", "geodesics", "spectra", "kernels", "fmaps",
            "matching"},
}
BASE = {"_version", "_deprecation", "_jax", "_options"}


def stage_of(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1 or parts[1] == "__main__":
        return "root"
    return "base" if parts[1] in BASE else parts[1]


def module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _runtime_nodes(tree: ast.AST):
    """Every node outside ``if TYPE_CHECKING:`` blocks (annotations only)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            stack.extend(node.orelse)
            continue
        yield node
        stack.extend(ast.iter_child_nodes(node))


def import_graph(root: Path) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(module -> package-internal modules it imports, module -> external top-level packages),
    function-level (lazy) imports included, ``TYPE_CHECKING`` blocks excluded."""
    files = {module_name(p, root): p for p in root.rglob("*.py")}
    internal: dict[str, set[str]] = {m: set() for m in files}
    external: dict[str, set[str]] = {m: set() for m in files}
    top = root.name
    for mod, path in files.items():
        is_pkg = path.name == "__init__.py"
        package = mod if is_pkg else mod.rpartition(".")[0]
        for node in _runtime_nodes(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    name = alias.name
                    if name.split(".")[0] == top:
                        internal[mod].add(name)
                    else:
                        external[mod].add(name.split(".")[0])
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[:len(base) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] != top:
                    external[mod].add(target.split(".")[0])
                    continue
                subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in files]
                internal[mod].update(subs)
                if len(subs) < len(node.names) or target != package:
                    internal[mod].add(target)
        internal[mod].discard(mod)
    return internal, external


def layout_problems(root: Path) -> list[str]:
    """Every violation of the layout rules in the package at ``root``."""
    internal, external = import_graph(root)
    problems = []
    for mod, deps in internal.items():
        s = stage_of(mod)
        for dep in deps:
            d = stage_of(dep)
            if s == "root" or d == s:
                continue
            if d == "root" or d not in ALLOWED[s]:
                problems.append(f"upward or sideways import: {mod} ({s}) imports {dep} ({d})")
    # cycles among modules (Tarjan-free: DFS with colours)
    colour: dict[str, int] = {}

    def visit(m, path):
        colour[m] = 1
        for d in sorted(internal.get(m, ())):
            if colour.get(d) == 1:
                problems.append("import cycle: " + " -> ".join(path[path.index(d):] + [d]))
            elif d in internal and colour.get(d) is None:
                visit(d, path + [d])
        colour[m] = 2

    for m in sorted(internal):
        if colour.get(m) is None:
            visit(m, [m])
    for mod, ext in external.items():
        if stage_of(mod) in ("kernels", "matching") and "scipy" in ext:
            problems.append(f"{mod} is a JAX stage but imports scipy")
    for path in root.rglob("*.py"):
        n = len(path.read_text().splitlines())
        if n > MAX_LINES:
            problems.append(f"{path.relative_to(root.parent)} has {n} lines (> {MAX_LINES})")
    return problems


def test_layout_holds():
    assert layout_problems(PACKAGE) == []


def _fake_package(tmp_path, files: dict[str, str]) -> Path:
    root = tmp_path / "jghks"
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(textwrap.dedent(text))
    for d in [root, *[p for p in root.rglob("*") if p.is_dir()]]:
        (d / "__init__.py").touch()
    return root


def test_the_layout_check_finds_cycles_upward_imports_and_scipy_in_kernels(tmp_path):
    """The checker itself: the 0.1 defects (mesh <-> repair cycle, __version__ from the root,
    scipy in a kernel, a long module) are each reported."""
    root = _fake_package(tmp_path, {
        "mesh/container.py": "def load():\n    from .repair import fix\n",
        "mesh/repair.py": "from .container import load\n",
        "app/pipeline.py": "from .. import __version__\n",
        "kernels/frames.py": "import scipy.sparse\nfrom ..mesh import container\n",
        "operators/dec.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                            "    from ..spectra import x\n" + "\n" * 401,
    })
    found = "\n".join(layout_problems(root))
    assert "import cycle: jghks.mesh.container -> jghks.mesh.repair -> jghks.mesh.container" \
        in found or "import cycle: jghks.mesh.repair -> jghks.mesh.container" in found
    assert "jghks.app.pipeline (app) imports jghks (root)" in found
    assert "jghks.kernels.frames is a JAX stage but imports scipy" in found
    assert "jghks.kernels.frames (kernels) imports jghks.mesh.container (mesh)" in found
    assert "operators/dec.py has" in found
    assert "imports jghks.spectra" not in found  # annotations only: not an import at run time


def test_import_loads_no_plotting_dask_or_tqdm():
    code = ("import jghks, sys; print(sorted(m for m in sys.modules "
            "if m.split('.')[0] in ('matplotlib','dask','tqdm')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def _module_constants(root: Path) -> dict[str, list[str]]:
    found: dict[str, list[str]] = {}
    for path in root.rglob("*.py"):
        for node in ast.parse(path.read_text()).body:
            targets = (node.targets if isinstance(node, ast.Assign)
                       else [node.target] if isinstance(node, ast.AnnAssign) else [])
            for t in targets:
                for name in ([t] if isinstance(t, ast.Name) else getattr(t, "elts", [])):
                    if isinstance(name, ast.Name) and name.id.isupper() and len(name.id) > 2:
                        found.setdefault(name.id, []).append(str(path.relative_to(root)))
    return found


def test_every_constant_is_defined_once():
    """GHKS_INVARIANTS and DENSE_MAX had two definitions each in 0.1."""
    twice = {k: v for k, v in _module_constants(PACKAGE).items() if len(v) > 1}
    assert twice == {}


def test_mesh_is_built_only_through_from_arrays():
    """No module calls the raw constructor (0.1: cut.py) or builds unvalidated meshes with zero
    coordinates to reach topology (0.1: repair.py, diagnose.py): topology is free functions."""
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        tree = ast.parse(path.read_text())
        ours = any(isinstance(n, ast.ImportFrom) and (n.level or (n.module or "").startswith(
            "jghks")) and any(a.name == "Mesh" for a in n.names) for n in ast.walk(tree))
        if not ours:  # e.g. jax.sharding.Mesh
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                f = node.func
                if (isinstance(f, ast.Name) and f.id == "Mesh") or (
                        isinstance(f, ast.Attribute) and f.attr == "_unchecked"):
                    offenders.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    assert offenders == []
    assert not hasattr(jghks.Mesh, "_unchecked")


def test_connected_components_live_in_topology_only():
    """The orientation double cover, fans, boundary loops and face pieces had two copies each
    (mesh/repair, mesh/diagnose, cut): now only topology builds such graphs."""
    users = set()
    for path in PACKAGE.rglob("*.py"):
        for node in _runtime_nodes(ast.parse(path.read_text())):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and "csgraph" in ast.unparse(node):
                users.add(module_name(path, PACKAGE))
    assert users <= {"jghks.mesh.topology", "jghks.linalg.factor", "jghks.spectra.coexact"}


# ---------------------------------------------------------------------- deprecated spellings
MOVED = [("jghks.shapes", "jghks.mesh.shapes"), ("jghks.viz", "jghks.app.figures"),
         ("jghks.pipeline", "jghks.app.pipeline"), ("jghks.descriptors", "jghks.kernels.descriptors")]


def test_old_module_paths_warn_and_give_the_new_module():
    """``import jghks.<old>`` in a fresh interpreter (where nothing imported it yet): a
    DeprecationWarning naming the new place, then the very same module object."""
    code = textwrap.dedent(f"""
        import importlib, warnings
        for old, new in {MOVED!r}:
            warnings.simplefilter("error")
            target = importlib.import_module(new)
            try:
                importlib.import_module(old)
            except DeprecationWarning as w:
                assert new in str(w), w
            else:
                raise SystemExit("no warning for " + old)
            warnings.simplefilter("ignore")
            assert importlib.import_module(old) is target
            import jghks
            assert getattr(jghks, old.split(".")[1]) is target
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "ok", out.stderr


def test_attribute_access_to_an_old_module_warns():
    with pytest.warns(DeprecationWarning, match="jghks.kernels.sharding"):
        mod = jghks.sharding
    from jghks.kernels import sharding

    assert mod is sharding
    with pytest.raises(AttributeError):
        jghks.no_such_module  # noqa: B018


def test_renamed_keywords_warn_and_mean_the_same():
    mesh = shapes.square(6)
    new = jghks.compute_signatures(mesh, k=6, ts=4, hodge1_stiffness="dec")
    with pytest.warns(DeprecationWarning, match="hodge1_stiffness="):
        old = jghks.compute_signatures(mesh, k=6, ts=4, stiffness_star1="dec")
    np.testing.assert_array_equal(new["evals1"], old["evals1"])
    np.testing.assert_array_equal(new["ghks_trace"], old["ghks_trace"])
    with pytest.raises(TypeError, match="pass hodge1_stiffness= only"):
        jghks.compute_signatures(mesh, k=6, ts=4, stiffness_star1="dec",
                                 hodge1_stiffness="dec")
    import json

    params = json.loads(str(new["metadata"]))["parameters"]
    assert params["hodge1_stiffness"] == params["stiffness_star1"] == "dec"


def test_run_batch_takes_ts_and_warns_on_times(tmp_path):
    mesh = shapes.square(5)
    folder = tmp_path / "in"
    folder.mkdir()
    import trimesh

    trimesh.Trimesh(mesh.verts, mesh.faces, process=False).export(folder / "sq.obj")
    r = jghks.run_batch([folder], tmp_path / "a", k=5, ts=3, workers=0, progress=False)
    assert len(r.done) == 1
    with pytest.warns(DeprecationWarning, match="use ts="):
        r = jghks.run_batch([folder], tmp_path / "b", k=5, times=3, workers=0, progress=False)
    assert len(r.done) == 1
    a = jghks.load_signatures(tmp_path / "a", "sq")
    b = jghks.load_signatures(tmp_path / "b", "sq")
    np.testing.assert_array_equal(a["ts"], b["ts"])


def test_cli_old_option_spelling_still_works(capsys):
    from jghks.app import cli

    path = str(Path(__file__).parent / "data" / "sphere.obj")
    assert cli.main(["spectra", path, "-k", "6", "--stiffness-star1", "dec"]) == 0
    old = capsys.readouterr()
    assert "--stiffness-star1 is deprecated" in old.err
    assert cli.main(["spectra", path, "-k", "6", "--hodge1-stiffness", "dec"]) == 0
    new = capsys.readouterr()
    assert "deprecated" not in new.err
    strip = [ln for ln in old.out.splitlines() if " s:" not in ln]  # timings differ
    assert strip == [ln for ln in new.out.splitlines() if " s:" not in ln]
    assert "hodge1_stiffness=dec" in new.out
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert cli.main(["spectra", path, "-k", "6"]) == 0
