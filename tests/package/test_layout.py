"""The package layout: stages that import only downwards, no cycles, JAX modules without scipy,
one definition per constant, no compatibility spellings."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import jghks
from jghks.matching import fit
from jghks.mesh import shapes
from jghks.spectra import solvers

PACKAGE = Path(jghks.__file__).parent

#: What each stage may import (besides itself). The root package and __main__ are the top.
HOST = {"base", "linalg", "mesh", "operators", "geodesics", "spectra"}
ALLOWED = {
    "base": set(),
    "linalg": {"base"},
    "mesh": {"base"},
    "operators": {"base", "linalg", "mesh"},
    "geodesics": {"base", "linalg", "mesh", "operators"},
    "spectra": {"base", "linalg", "mesh", "operators"},
    "kernels": {"base"},
    "bridge": HOST | {"kernels"},
    "diff": HOST | {"kernels", "bridge"},
    "api": HOST | {"kernels", "bridge"},
    "matching": HOST | {"kernels", "bridge", "api"},
    "files": {"base", "kernels"},
    "cli": HOST | {"kernels", "bridge", "api", "matching", "files"},
}
#: The JAX modules: no scipy (the matching stage's end-to-end module solves spectra on the host).
JAX_ONLY = ("jghks.kernels", "jghks.matching.fmaps", "jghks.matching.fit",
            "jghks.matching.evaluate")
BASE = {"_version", "_jax", "options"}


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
        if mod.startswith(JAX_ONLY) and "scipy" in ext:
            problems.append(f"{mod} is a JAX stage but imports scipy")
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
    """The checker itself: a cycle (mesh <-> repair), __version__ from the root, scipy in a
    kernel and an upward import are each reported; an annotation-only import is not."""
    root = _fake_package(tmp_path, {
        "mesh/container.py": "def load():\n    from .repair import fix\n",
        "mesh/repair.py": "from .container import load\n",
        "api/compute.py": "from .. import __version__\n",
        "kernels/frames.py": "import scipy.sparse\nfrom ..mesh import container\n",
        "operators/dec.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                            "    from ..spectra import x\n",
    })
    found = "\n".join(layout_problems(root))
    assert "import cycle: jghks.mesh.container -> jghks.mesh.repair -> jghks.mesh.container" \
        in found or "import cycle: jghks.mesh.repair -> jghks.mesh.container" in found
    assert "jghks.api.compute (api) imports jghks (root)" in found
    assert "jghks.kernels.frames is a JAX stage but imports scipy" in found
    assert "jghks.kernels.frames (kernels) imports jghks.mesh.container (mesh)" in found
    assert "imports jghks.spectra" not in found  # annotations only: not an import at run time


def test_import_loads_no_plotting_dask_or_tqdm():
    code = ("import jghks, sys; print(sorted(m for m in sys.modules "
            "if m.split('.')[0] in ('matplotlib','dask','tqdm')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_import_changes_no_global_jax_config():
    code = ("import jax, jghks, jghks.cli.main; import jax.numpy as jnp; "
            "assert not jax.config.jax_enable_x64; assert jnp.ones(1).dtype == jnp.float32; "
            "print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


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
    """A constant (GHKS_INVARIANTS, DENSE_MAX, ...) has one definition; other modules import it."""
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


# ------------------------------------------------------------------- no compatibility spellings
def test_no_old_module_paths_or_keyword_spellings():
    """0.3 has no shims: the 0.1 module paths, the 0.1 keywords and CLI spelling are gone (listed
    in CHANGELOG.md), with Python's and argparse's own errors."""
    code = "import jghks.pipeline"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert "ModuleNotFoundError" in out.stderr
    with pytest.raises(AttributeError):
        jghks.viz  # noqa: B018
    with pytest.raises(TypeError, match="stiffness_star1"):
        jghks.compute_signatures(shapes.square(4), k=4, n_times=3, stiffness_star1="dec")
    assert not any(isinstance(f, type) and "Moved" in f.__name__ for f in map(type, sys.meta_path))
    # the 0.1 solver strings and keywords: refused with the object to use, no translation left
    assert not hasattr(solvers, "_LEGACY") and not hasattr(solvers, "_NAMES")
    mesh = shapes.square(4)
    with pytest.raises(TypeError, match=r"jghks\.ShiftInvert\(\).*removed in 0\.3"):
        jghks.spectrum0(mesh, 4, solver="shift-invert")
    with pytest.raises(TypeError, match=r"driver=.*jghks\.Arpack"):
        jghks.spectrum0(mesh, 4, driver="arpack")
    # no private fit behind a public wrapper: the jitted fit is public (minimise_time_weights),
    # fit_time_weights adds only the non-convergence warning; the tensor form is gone
    assert not hasattr(fit, "_fit") and hasattr(fit.minimise_time_weights, "lower")
    changelog = (PACKAGE.parent / "CHANGELOG.md").read_text()
    for removed in ("stiffness_star1", "--stiffness-star1", "jghks.pipeline", "times=",
                    '"shift-invert"', "check_count", "fit_time_weights(anchors, candidates)"):
        assert removed in changelog


def test_app_modules_are_importable_by_their_documented_paths():
    """The README's module paths exist (0.2's README named a namespace without __init__)."""
    import importlib

    for mod in ("jghks.api.compute", "jghks.files.store", "jghks.cli.main", "jghks.bridge",
                "jghks.matching.fmaps", "jghks.options"):
        importlib.import_module(mod)
    assert jghks.fmaps is importlib.import_module("jghks.matching.fmaps")


def test_kernel_tests_run_on_fixed_spectra_without_the_pipeline():
    """tests/kernels import neither jghks.api nor jghks.cli and call no eigensolver: they take
    their spectra from the dense, once-per-run fixture of tests/kernels/conftest.py (which also
    switches the solvers off while they run)."""
    banned_modules = ("jghks.api", "jghks.cli")
    banned_names = {"api", "cli", "spectrum0", "spectrum1", "spectra01", "eigenpairs",
                    "shift_invert", "compute_signatures", "signatures_batch", "compute_hks",
                    "match_meshes", "run_batch"}
    folder = PACKAGE.parent / "tests" / "kernels"
    offenders = []
    for path in sorted(folder.glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mods = [node.module or ""] + [f"{node.module}.{a.name}" for a in node.names]
            else:
                mods = []
            if any(m.startswith(banned_modules) for m in mods):
                offenders.append(f"{path.name}:{node.lineno} imports {mods}")
            if isinstance(node, ast.Attribute) and node.attr in banned_names and \
                    ast.unparse(node.value).startswith("jghks"):
                offenders.append(f"{path.name}:{node.lineno} uses {ast.unparse(node)}")
    assert offenders == []
    assert (folder / "conftest.py").read_text().count("scipy.linalg.eigh") >= 1


def test_kernels_take_arrays_not_meshes():
    """kernels/ is arrays -> arrays: no kernel function takes a mesh, reads numpy host data of
    one or builds a geometry; what turns a mesh into arrays is jghks.bridge (no exception; a
    Signatures reading its own ``verts`` field, an array, is not a mesh)."""
    offenders = []
    for path in (PACKAGE / "kernels").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.Lambda)):
                names = [a.arg for a in node.args.args + node.args.kwonlyargs]
                if any(n == "mesh" or n.startswith("mesh_") for n in names):
                    offenders.append(f"{path.name}:{node.lineno}")
            own = isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                and node.value.id == "self"
            if isinstance(node, ast.Attribute) and node.attr in ("verts", "n_edges", "edges") \
                    and not own:
                offenders.append(f"{path.name}:{node.lineno} reads .{node.attr}")
    assert offenders == []
