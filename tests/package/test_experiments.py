"""Smoke tests of the experiment scripts (experiments/): each core function on a tiny mesh with a
small k, checking properties of its output that must hold, so the scripts cannot silently rot."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import jghks
import jghks.mesh.shapes as shapes

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))

import claims  # noqa: E402
import figures  # noqa: E402
import table1  # noqa: E402

SPOT = Path(jghks.__file__).resolve().parent / "data" / "spot_low_resolution.obj"


def test_table1_methods_agree_and_table_has_paper_column():
    rows = table1.table({"square10": shapes.square(10)}, k=6, repeats=1, log=lambda s: None)
    assert {(r["problem"], r["method"]) for r in rows} == {
        (p, m) for p in ("delta0", "delta1") for m in table1.METHODS}
    for r in rows:
        assert r["median_s"] > 0
        assert r["max_eval_diff_rel"] < 1e-8  # jghks and plain scipy find the same eigenvalues
        assert r["max_residual"] < 1e-8
    md = table1.markdown(rows)
    assert "square10" in md and md.count("\n|") >= 8
    rows[0]["mesh"] = "square64"  # the paper's numbers appear beside ours for its meshes
    assert "13.4" in table1.markdown([dict(r, mesh="square64") for r in rows])


def test_figures_render_with_bounded_saturation(tmp_path):
    spec = dict(figures.FIGURES["fig5"])
    info = figures.make_figure("fig5", spec, [shapes.square(10)], tmp_path, k=12, n_panels=3,
                               log=lambda s: None)
    png = tmp_path / "fig5.png"
    assert png.stat().st_size > 1000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    sat = np.array(info["saturated_fraction"])
    assert sat.shape == (5, 3)  # five rows (smaller, larger, trace, det, HKS), three t
    assert sat.max() < 0.25  # 1st-99th percentile limits: most faces are inside the scale
    assert np.all(np.diff(info["ts_shown"]) > 0)
    # poses: one set of time scales for all, so two copies of one mesh give identical rows
    m = jghks.load_mesh(SPOT)
    spec4 = dict(figures.FIGURES["fig4"], meshes=["a", "b"], z_up=False)
    info4 = figures.make_figure("fig4", spec4, [m, m], tmp_path, k=12, n_panels=2,
                                log=lambda s: None)
    assert info4["saturated_fraction"][0] == info4["saturated_fraction"][1]


def test_claim_a_sphere_isotropic_square_not():
    rows = claims.claim_a({"ico": shapes.icosphere(2), "sq": shapes.square(12)}, k=30)
    ico, sq = rows
    assert ico["median"] > 0.98 and ico["frac_above_0.9"] > 0.95
    assert sq["median_boundary_faces"] < 0.5 * sq["median_interior_faces"]
    assert "| ico |" in claims.table_a(rows)


def test_claim_b_limits():
    rows = claims.claim_b({"ico": shapes.icosphere(2), "torus": shapes.torus(16, 8)}, k=20)
    ico, torus = rows
    assert ico["beta1"] == 0 and ico["int_tr_100_over_lam1"] < 1e-20
    assert torus["beta1"] == 2 == torus["zero_evals_delta1"]
    assert abs(torus["int_tr_100_over_lam1"] - 2.0) < 1e-6
    for r in rows:  # HKS -> 1 / area
        assert abs(r["hks_area_min"] - 1) < 1e-6 and abs(r["hks_area_max"] - 1) < 1e-6


def test_claim_c_permuted_rigid_copy_matches_exactly():
    a = jghks.load_mesh(SPOT)
    rng = np.random.default_rng(1)
    p = rng.permutation(a.n_verts)
    inv = np.argsort(p)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    b = jghks.Mesh.from_arrays(a.verts[p] @ q.T, inv[a.faces])  # vertex i of b = p[i] of a
    rows = claims.claim_c({"fam": [("a", a, np.arange(a.n_verts)), ("b", b, inv)]}, k=20)
    (row,) = rows
    for s in claims.SIGNATURES_C:
        assert row[f"{s}_corr"] < 1e-6 < 1e-2 < row[f"{s}_rand"]
        assert row[f"{s}_rank"] == 0.0  # the true match is always the nearest descriptor
    assert "fam (1)" in claims.table_c(rows)


def test_claim_d_dirichlet_vanishes_on_boundary_and_influence_decays():
    ico = shapes.icosphere(3)
    keep = claims.cut_disc(ico, 0, 0.15 * np.sqrt(ico.total_area))
    assert 0 < (~keep).sum() < 0.2 * ico.n_faces
    cases = claims.claim_d({"ico": (ico, keep, "a disc")}, k=20, n_t=3)
    (case,) = cases
    assert case["verts_cut"] < case["verts"] and case["boundary_verts"] > 0
    # the hole creates a nearly harmonic 1-form: a Delta1 eigenvalue far below the closed one's
    ev = case["lowest_evals"]
    assert ev["delta1 cut absolute (1st)"] < 0.5 * ev["delta1 full (1st)"]
    rows = {(r["signature"], r["mode"], r["t_index"]): r for r in case["rows"]}
    assert len(rows) == len(claims.SIGNATURES_D) * 2 * 3
    # HKS with Dirichlet conditions is zero on the boundary: a relative change of 1 there
    assert rows[("HKS Dirichlet", "raw", 0)]["median_by_bin"][0] > 0.9
    # at the smallest t the change is largest near the cut and small far from it
    for label, _, _ in claims.SIGNATURES_D:
        meds = rows[(label, "raw", 0)]["median_by_bin"]
        assert meds[0] > meds[-1] and meds[-1] < 0.1
    md = claims.summary_d(cases) + claims.table_d(cases)
    assert "HKS Neumann" in md and "trace K1 relative" in md


def test_claim_e_correlation_in_range_and_split_by_boundary():
    rows = claims.claim_e({"spot": jghks.load_mesh(SPOT), "sq": shapes.square(12)}, k=20,
                          near=0.1)
    spot, sq = rows
    assert -1 <= spot["all_small_t"] <= 1 and "far_small_t" not in spot
    assert sq["near_n"] > 0 and sq["far_n"] > 0 and sq["near_n"] + sq["far_n"] == 144
    assert "| sq |" in claims.table_e(rows)


def test_fmaps_pairs_saved_one_by_one_merge_into_the_same_accumulators(tmp_path):
    """experiments/fmaps.py --pair-dir: each finished pair is saved (atomically) and a re-run
    or --merge reads it back into the same per-method lists, mirror errors and flips included
    (pyFM-style methods without a mirror keep None)."""
    import fmaps

    rng = np.random.default_rng(0)
    acc = {m: {z: ([], [], []) for z in ("fmap", "zoomout")} for m in ("HKS", "Sumner")}
    for i in range(2):
        for z in ("fmap", "zoomout"):
            e = rng.random(5)
            acc["HKS"][z][0].append(e)
            acc["HKS"][z][1].append(e / 2)
            acc["HKS"][z][2].append(bool(i))
            for lst, x in zip(acc["Sumner"][z], (rng.random(4), None, None)):
                lst.append(x)
        fmaps.save_pair(tmp_path / f"{i:03d}.npz", acc)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["000.npz", "001.npz"]  # no temporary
    back = {m: {z: ([], [], []) for z in ("fmap", "zoomout")} for m in acc}
    for i in range(2):
        fmaps.load_pair(tmp_path / f"{i:03d}.npz", back)
    for m in acc:
        for z in acc[m]:
            for a, b in zip(acc[m][z], back[m][z]):
                assert len(a) == len(b) == 2
                for x, y in zip(a, b):
                    assert (x is None and y is None) or np.array_equal(x, y)
    assert fmaps.summary(*back["HKS"]["zoomout"])["flips"] == 1
