"""Smoke test of experiments/matching.py on tiny meshes built in code (a few seconds)."""

import importlib.util
import sys
from pathlib import Path

import numpy as np

import jghks
from jghks.mesh import shapes

ROOT = Path(__file__).resolve().parents[2]


def load_experiment():
    spec = importlib.util.spec_from_file_location("exp_matching", ROOT / "experiments" / "matching.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def bumpy(seed: int, stretch: float) -> jghks.Mesh:
    """An icosphere with seeded radial bumps (no symmetry left), stretched along x."""
    m = shapes.icosphere(3)
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(6, 3))
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    u = m.verts / np.linalg.norm(m.verts, axis=1, keepdims=True)
    r = 1 + 0.15 * np.exp(-8 * (1 - u @ centres.T)).sum(axis=1)
    return jghks.Mesh.from_arrays(u * r[:, None] * [stretch, 1, 1], m.faces, name=f"b{seed}-{stretch}")


def test_matching_experiment_runs_and_measures(tmp_path):
    E = load_experiment()

    def shape(cls, seed, stretch, i):
        mesh = E.unit_area(bumpy(seed, stretch))
        mesh = jghks.Mesh.from_arrays(mesh.verts, mesh.faces, name=f"{cls}{i}")
        return E.Shape(f"{cls}{i}", cls, mesh, np.arange(mesh.n_verts), None)

    train = {f"a{i}": shape("a", 1, s, i) for i, s in enumerate((1.0, 1.2))}
    test = {"b0": shape("b", 2, 1.0, 0)}
    test["b2"] = E.Shape("b2", "b", test["b0"].mesh, test["b0"].gt, None)  # an exact copy
    res = E.run(train, test, [("a0", "a1")], [("b0", "b2")],
                k=20, n_times=4, n_queries=150, cache=None, partial_train=2, log=lambda m: None)
    full = res["full"]
    assert set(full) == {f"tosca/{v}/{w}" for v in E.FULL_VARIANTS for w in ("uniform", "fitted")}
    for v in E.FULL_VARIANTS:  # identical shapes: every match exact with uniform weights
        r = full[f"tosca/{v}/uniform"]
        assert r["top1"] == 1.0 and r["mean_err"] == 0.0 and r["auc"] == 1.0
    assert len(res["partial"]) == 3 * len(E.PARTIAL_VARIANTS) * 2
    for r in res["partial"].values():
        assert 0 < r["n"] <= 150 and 0 <= r["top1"] <= 1 and 0 <= r["auc"] <= 1
        assert np.all(np.diff(r["curve"]) >= 0)
    for entry in res["weights"].values():
        w = np.asarray(entry["w"])
        assert np.all(np.isfinite(w)) and np.all(w >= 0) and w.max() > 0
    md = E.table(res, "partial")
    assert md.count("\n") == len(res["partial"]) + 1
    E.plot_curves(res, "full", tmp_path / "c.png")
    E.plot_weights(res, tmp_path / "w.png")
    assert (tmp_path / "c.png").stat().st_size > 1000 and (tmp_path / "w.png").stat().st_size > 1000
