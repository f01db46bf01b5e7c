"""The paper's qualitative claims (section 6), each turned into a number.

(a) closed surfaces: the two eigenvalues of K1 are nearly equal everywhere (so trace and
    determinant carry the same information) -- the distribution of smaller / larger over faces
    and t, on closed meshes and, for contrast, on meshes with boundary;
(b) large-t limits: ∫ tr K1 -> 0 for genus 0 and -> the number of harmonic 1-forms (beta1)
    otherwise; HKS -> the constant 1 / area;
(c) isometry invariance: on poses with ground-truth correspondence (TOSCA ``corres/*.vts``,
    one-based, row k the same point in every shape; Sumner's cat: identity), the relative
    difference of each signature at corresponding points against non-corresponding ones, and
    the rank of the true match when points are matched by their signature over t;
(d) boundary influence (the central claim, "the HKS seems to be much more influenced by the
    boundary than tr K1"): a geodesic disc is cut out of a closed mesh, so every remaining
    vertex and face corresponds to one of the uncut mesh; the relative change of each signature
    (HKS Neumann and Dirichlet; the four GHKS invariants with absolute and relative boundary
    conditions) as a function of the distance to the new boundary.

k = 100 eigenpairs throughout. Signatures are compared raw (the kernels' own values: the local
quantity the claim is about; but the HKS holds the constant term 1/area, which a cut changes) and
as the paper normalizes them (HKS / heat trace, GHKS / ∫ tr K1), in (d) multiplied by the area
of the mesh they are computed on (mean 1 on each mesh: half of a surface would otherwise differ
by a factor 2 everywhere).

    python experiments/claims.py --data ../shared/meshes --out experiments/out [--only a,b,c,d]

(e) tr K1 and HKS "behave alike for small t (HKS high where tr K1 is low and vice versa), differ
    for large t; with boundary only away from it": their rank correlation over vertices.

Writes OUT/claims/claim_{a,b,c,d,e}.md and .json.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra
from scipy.spatial.distance import cdist

import jghks
import jghks.cli.render
from jghks._jax import x64 as _x64

INVARIANTS = ("smaller", "larger", "trace", "det")


def _signatures(mesh, k, ts=None, **kw):
    # the paper's claims compare the HKS and the GHKS at the same t: the shared grid
    kw.setdefault("shared_times", True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", jghks.HodgeFallbackWarning)
        return jghks.compute_signatures(mesh, k=k, ts=ts, **kw)


def _q(x, p):
    return float(np.percentile(x, p))


# ------------------------------------------------------------------------------------ (a)
def claim_a(meshes: dict, k: int = 100) -> list[dict]:
    """Per mesh: quantiles over all faces and all 100 t of smaller / larger eigenvalue of K1,
    the fraction of (face, t) above 0.9, the median over t of the Spearman correlation over
    faces between tr K1 and det K1, and the median ratio in the faces nearest the boundary."""
    from scipy.stats import spearmanr

    rows = []
    for name, mesh in meshes.items():
        r = _signatures(mesh, k)
        lo, hi = r["ghks_smaller"], r["ghks_larger"]
        ratio = np.where(hi > 0, lo / np.where(hi > 0, hi, 1.0), 1.0)
        nt = ratio.shape[0]
        thirds = [ratio[: nt // 3], ratio[nt // 3: 2 * nt // 3], ratio[2 * nt // 3:]]
        rng = np.random.default_rng(0)
        sub = rng.choice(mesh.n_faces, min(mesh.n_faces, 4000), replace=False)
        rho = [spearmanr(r["ghks_trace"][i, sub], r["ghks_det"][i, sub])[0] for i in range(nt)]
        row = {
            "mesh": name, "genus": mesh.genus, "boundary_loops": mesh.n_boundary_loops,
            "faces": mesh.n_faces, "min": float(ratio.min()), "p1": _q(ratio, 1),
            "p5": _q(ratio, 5), "median": _q(ratio, 50),
            "frac_above_0.9": float(np.mean(ratio > 0.9)),
            "median_small_t": _q(thirds[0], 50), "median_mid_t": _q(thirds[1], 50),
            "median_large_t": _q(thirds[2], 50),
            "spearman_tr_det_median": float(np.median(rho)),
        }
        if mesh.n_boundary_loops:
            bv = mesh.is_boundary_vertex
            touch = bv[mesh.faces].any(axis=1)
            row["median_boundary_faces"] = _q(ratio[:, touch], 50)
            row["median_interior_faces"] = _q(ratio[:, ~touch], 50)
        rows.append(row)
    return rows


def table_a(rows) -> str:
    lines = ["| mesh | genus | boundary loops | min | 1% | 5% | median | share > 0.9 | median, "
             "small / mid / large t | median at faces touching / not touching the boundary | "
             "Spearman(tr, det) median over t |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        b = (f"{r['median_boundary_faces']:.3f} / {r['median_interior_faces']:.3f}"
             if "median_boundary_faces" in r else "-")
        lines.append(
            f"| {r['mesh']} | {r['genus']} | {r['boundary_loops']} | {r['min']:.3f} | "
            f"{r['p1']:.3f} | {r['p5']:.3f} | {r['median']:.3f} | {r['frac_above_0.9']:.1%} | "
            f"{r['median_small_t']:.3f} / {r['median_mid_t']:.3f} / {r['median_large_t']:.3f} | "
            f"{b} | {r['spearman_tr_det_median']:.3f} |")
    return "\n".join(lines) + "\n"


def claim_e(meshes: dict, k: int = 100, near: float = 0.05) -> list[dict]:
    """tr K1 against the HKS: Spearman rank correlation over vertices (tr K1 / ∫tr K1 averaged to
    the vertices, HKS / heat trace) at each t; median over the first and the last third of the
    100 t. On meshes with boundary also separately for the vertices within ``near``·√area of the
    boundary and those farther away."""
    from scipy.stats import spearmanr

    rows = []
    rng = np.random.default_rng(0)
    for name, mesh in meshes.items():
        r = _signatures(mesh, k)
        tr, h = np.asarray(r["ghks_trace_vertex"]), np.asarray(r["hks_scaled"])
        nt = tr.shape[0]
        groups = {"all": np.arange(mesh.n_verts)}
        if mesh.n_boundary_loops:
            d = distance_from(mesh, mesh.boundary_vertices) / np.sqrt(mesh.total_area)
            groups["near"] = np.flatnonzero(d < near)
            groups["far"] = np.flatnonzero(d >= near)
        row = {"mesh": name, "genus": mesh.genus, "boundary_loops": mesh.n_boundary_loops}
        for g, idx in groups.items():
            idx = rng.choice(idx, min(len(idx), 4000), replace=False)
            rho = np.array([spearmanr(tr[i, idx], h[i, idx])[0] for i in range(nt)])
            row[f"{g}_small_t"] = float(np.median(rho[: nt // 3]))
            row[f"{g}_large_t"] = float(np.median(rho[2 * nt // 3:]))
            row[f"{g}_n"] = int(len(idx))
        rows.append(row)
    return rows


def table_e(rows) -> str:
    lines = ["Spearman correlation over vertices between tr K1 and HKS, median over the first / "
             "last third of the t range (near: within 0.05·√area of the boundary).", "",
             "| mesh | genus | boundary loops | all, small t | all, large t | far from the "
             "boundary, small t | near the boundary, small t |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        far = f"{r['far_small_t']:.2f}" if "far_small_t" in r else "-"
        nr = f"{r['near_small_t']:.2f}" if "near_small_t" in r else "-"
        lines.append(f"| {r['mesh']} | {r['genus']} | {r['boundary_loops']} | "
                     f"{r['all_small_t']:.2f} | {r['all_large_t']:.2f} | {far} | {nr} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------ (b)
def claim_b(meshes: dict, k: int = 100) -> list[dict]:
    """∫ tr K1(t) = Σ_i exp(-λ_i t) c_i with c_i = Σ_f A_f |I α_i(f)|² (the barycenter
    quadrature the signatures use), at the largest t of the Sun et al. range and far beyond
    (10 / λ_1 and 100 / λ_1, λ_1 the smallest nonzero Δ1 eigenvalue), against beta1; and the
    HKS at 100 / λ_1(Δ0) against 1 / area."""
    rows = []
    for name, mesh in meshes.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", jghks.HodgeFallbackWarning)
            s0 = jghks.spectrum0(mesh, min(k + 1, mesh.n_verts))
            s1 = jghks.spectrum1(mesh, min(k, mesh.n_edges))
        with _x64():  # float64 for these calls only; the global JAX setting is left alone
            vec = np.asarray(jghks.whitney_barycenter(mesh, s1, dtype=np.float64))
        c = np.einsum("kfd,kfd,f->k", vec, vec, mesh.areas)
        lam = np.asarray(s1.evals)
        zero = lam <= 1e-8 * lam.max()
        lam1 = lam[~zero].min()
        t_sun = 4 * np.log(10) / lam1

        def tr(t):
            return float(np.sum(np.exp(-lam * t) * c))

        lam0 = np.asarray(s0.evals)
        l01 = lam0[lam0 > 1e-8 * lam0.max()].min()
        h = (np.exp(-lam0 * 100 / l01)[None, :] * np.asarray(s0.evecs) ** 2).sum(axis=1)
        area = mesh.total_area
        rows.append({
            "mesh": name, "genus": mesh.genus, "boundary_loops": mesh.n_boundary_loops,
            "beta1": mesh.betti1, "zero_evals_delta1": int(zero.sum()),
            "int_tr_t_sun_max": tr(t_sun), "int_tr_10_over_lam1": tr(10 / lam1),
            "int_tr_100_over_lam1": tr(100 / lam1),
            "harmonic_norms_sum": float(c[zero].sum()),
            "hks_area_min": float(h.min() * area), "hks_area_max": float(h.max() * area),
        })
    return rows


def table_b(rows) -> str:
    lines = ["| mesh | genus | boundary loops | β1 | zero Δ1 eigenvalues | ∫tr K1 at t_max "
             "(Sun) | at 10/λ1 | at 100/λ1 | deviation of ∫tr K1(100/λ1) from β1 | "
             "largest deviation of HKS·area from 1 at 100/λ1(Δ0) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        dev = max(abs(r["hks_area_min"] - 1), abs(r["hks_area_max"] - 1))
        lines.append(
            f"| {r['mesh']} | {r['genus']} | {r['boundary_loops']} | {r['beta1']} | "
            f"{r['zero_evals_delta1']} | {r['int_tr_t_sun_max']:.4g} | "
            f"{r['int_tr_10_over_lam1']:.4g} | {r['int_tr_100_over_lam1']:.4g} | "
            f"{abs(r['int_tr_100_over_lam1'] - r['beta1']):.1e} | {dev:.1e} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------ (c)
SIGNATURES_C = ("hks", "smaller", "larger", "trace", "det")


def _vertex_signatures(res) -> dict:
    out = {"hks": np.asarray(res["hks_scaled"])}
    for inv in INVARIANTS:
        out[inv] = np.asarray(res[f"ghks_{inv}_vertex"])
    return out


def claim_c(families: dict, k: int = 100, n_t: int = 16, seed: int = 0) -> list[dict]:
    """``families`` maps a family name to a list of (pose name, Mesh, vts) with vts (n,) zero-
    based vertex ids, row j the same point in every pose. The first pose is the reference: its
    Δ1 time scales are used for all poses. For each pair (reference, pose) and signature:
    the median over points and t of |s_A - s_B| / mean(|s_A|, |s_B|) at corresponding points
    and at randomly paired ones, and the median percentile rank of the true match when every
    point of A is matched against all n points of B by the L2 distance of its descriptor
    (the signature at n_t log-spaced t, each t divided by its mean over the points)."""
    rows = []
    rng = np.random.default_rng(seed)
    for fam, poses in families.items():
        ref_name, ref_mesh, ref_vts = poses[0]
        ref = _signatures(ref_mesh, k)
        ts = np.asarray(ref["ts"])
        idx = np.unique(np.round(np.linspace(0, len(ts) - 1, n_t)).astype(int))
        sig_a = _vertex_signatures(ref)
        for name, mesh, vts in poses[1:]:
            res = _signatures(mesh, k, ts=ts)
            sig_b = _vertex_signatures(res)
            perm = rng.permutation(len(vts))
            row = {"family": fam, "pair": f"{ref_name}-{name}", "n_points": len(vts)}
            for s in SIGNATURES_C:
                A, B = sig_a[s][:, ref_vts], sig_b[s][:, vts]
                rel = lambda x, y: np.abs(x - y) / (0.5 * (np.abs(x) + np.abs(y)) + 1e-300)  # noqa
                row[f"{s}_corr"] = float(np.median(rel(A, B)))
                row[f"{s}_rand"] = float(np.median(rel(A, B[:, perm])))
                da = (A[idx] / A[idx].mean(axis=1, keepdims=True)).T  # (n, n_t)
                db = (B[idx] / B[idx].mean(axis=1, keepdims=True)).T
                d2 = cdist(da, db, "sqeuclidean")
                true = np.diag(d2)
                rank = (d2 < true[:, None]).sum(axis=1) / len(vts)
                row[f"{s}_rank"] = float(np.median(rank))
                row[f"{s}_top1pct"] = float(np.mean(rank < 0.01))
            rows.append(row)
    return rows


def table_c(rows) -> str:
    fams = list(dict.fromkeys(r["family"] for r in rows))
    lines = ["Median over pairs (min-max over pairs in brackets).", "",
             "| family (pairs) | signature | rel. difference, corresponding | rel. difference, "
             "random pairs | ratio | median rank of the true match | true match in the top 1% |",
             "|---|---|---|---|---|---|---|"]
    for fam in fams:
        rs = [r for r in rows if r["family"] == fam]
        for s in SIGNATURES_C:
            def m(key):
                v = np.array([r[f"{s}_{key}"] for r in rs])
                return np.median(v), v.min(), v.max()
            c, cr, rk, top = m("corr"), m("rand"), m("rank"), m("top1pct")
            lab = "HKS / heat trace" if s == "hks" else f"{s} K1 / ∫tr K1 (vertex average)"
            lines.append(
                f"| {fam} ({len(rs)}) | {lab} | {c[0]:.3f} [{c[1]:.3f}-{c[2]:.3f}] | "
                f"{cr[0]:.3f} [{cr[1]:.3f}-{cr[2]:.3f}] | {cr[0] / c[0]:.1f} | "
                f"{rk[0]:.2%} [{rk[1]:.2%}-{rk[2]:.2%}] | "
                f"{top[0]:.1%} [{top[1]:.1%}-{top[2]:.1%}] |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------ (d)
def edge_graph(mesh) -> sp.csr_matrix:
    e = mesh.edges
    w = np.linalg.norm(mesh.verts[e[:, 0]] - mesh.verts[e[:, 1]], axis=1)
    n = mesh.n_verts
    return sp.coo_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                         shape=(n, n)).tocsr()


def distance_from(mesh, sources) -> np.ndarray:
    """Distance along the surface from a set of vertices: ``jghks.geodesic_distance`` (heat
    method) where the library has it, else Dijkstra on the edge graph (a few % longer)."""
    if hasattr(jghks, "geodesic_distance"):
        return np.asarray(jghks.geodesic_distance(mesh, np.asarray(sources)))
    return dijkstra(edge_graph(mesh), indices=np.asarray(sources), min_only=True)


def submesh(mesh, keep_faces) -> tuple:
    """The mesh made of the faces ``keep_faces`` (bool mask), and the map new -> old vertex id
    (``jghks.submesh`` where the library has it)."""
    if hasattr(jghks, "submesh"):
        return jghks.submesh(mesh, keep_faces)
    faces = mesh.faces[keep_faces]
    used = np.unique(faces)
    new = -np.ones(mesh.n_verts, int)
    new[used] = np.arange(len(used))
    return jghks.Mesh.from_arrays(mesh.verts[used], new[faces], name=mesh.name + "-cut"), used


def face_correspondence(mesh, cut, vmap) -> np.ndarray:
    """(f_cut,) index in ``mesh`` of every face of ``cut`` (through the vertex map: a cleaning
    submesh may drop more faces than asked, so the kept mask alone is not the map)."""
    key = {tuple(sorted(f)): i for i, f in enumerate(mesh.faces.tolist())}
    return np.array([key[tuple(sorted(f))] for f in vmap[cut.faces].tolist()])


SIGNATURES_D = [("HKS Neumann", "hks", "N"), ("HKS Dirichlet", "hks", "D")] + [
    (f"{inv} K1 {bc}", inv, bc[0].upper()) for bc in ("absolute", "relative")
    for inv in INVARIANTS]


def cut_disc(mesh, center: int, radius: float) -> np.ndarray:
    """Keep-faces mask that removes every face with a corner closer than ``radius`` (geodesic)
    to vertex ``center``."""
    d = distance_from(mesh, [center])
    return ~(d[mesh.faces] < radius).any(axis=1)


def cut_halfspace(mesh, axis: int, fraction: float) -> np.ndarray:
    """Keep-faces mask of the faces whose centroid lies above ``fraction`` of the extent along
    coordinate ``axis``."""
    c = mesh.verts[mesh.faces].mean(axis=1)[:, axis]
    lo, hi = mesh.verts[:, axis].min(), mesh.verts[:, axis].max()
    return c > lo + fraction * (hi - lo)


def claim_d(cases: dict, k: int = 100, n_t: int = 5, bins=(0.0, 0.05, 0.1, 0.2, 0.4, np.inf)):
    """``cases`` maps a name to (closed Mesh, keep-faces mask, description of the cut). Returns
    per case, signature, t and distance bin (distance to the new boundary in units of sqrt(area)
    of the uncut mesh) the median relative change |s_cut - s_full| / |s_full| over the points in
    the bin, raw and normalized, and the 'reach': the smallest bin edge beyond which every bin's
    median change is below 5%; and the lowest eigenvalues of both meshes, which explain it."""
    out = []
    for name, (mesh, keep, what) in cases.items():
        L = np.sqrt(mesh.total_area)
        cut, vmap = submesh(mesh, keep)
        bnd = np.flatnonzero(cut.is_boundary_vertex)
        dist_v = distance_from(cut, bnd) / L
        dist_f = dist_v[cut.faces].mean(axis=1)
        full = _signatures(mesh, k)
        ts_all = np.asarray(full["ts"])
        ti = jghks.files.contents.pick_times(ts_all, n_t)
        ts = ts_all[ti]
        full = _signatures(mesh, k, ts=ts)
        cutN = _signatures(cut, k, ts=ts, bc0="neumann", bc1="absolute")
        cutD = _signatures(cut, k, ts=ts, bc0="dirichlet", bc1="relative")
        face_map = face_correspondence(mesh, cut, vmap)
        case = {"case": name, "verts": mesh.n_verts, "verts_cut": cut.n_verts,
                "boundary_verts": len(bnd), "cut": what, "ts": ts.tolist(),
                "area_ratio": cut.total_area / mesh.total_area,
                "lowest_evals": {
                    "delta0 full (2nd)": float(full["evals0"][1]),
                    "delta0 cut Neumann (2nd)": float(cutN["evals0"][1]),
                    "delta0 cut Dirichlet (1st)": float(cutD["evals0"][0]),
                    "delta1 full (1st)": float(full["evals1"][0]),
                    "delta1 cut absolute (1st)": float(cutN["evals1"][0]),
                    "delta1 cut relative (1st)": float(cutD["evals1"][0])},
                "sqrt_t_over_L": (np.sqrt(ts) / L).tolist(), "rows": []}
        for label, key, bc in SIGNATURES_D:
            res = cutN if bc in "NA" else cutD
            for mode in ("raw", "normalized"):
                if key == "hks":
                    a = full["hks" if mode == "raw" else "hks_scaled"][:, vmap]
                    b = res["hks" if mode == "raw" else "hks_scaled"]
                    dist = dist_v
                else:
                    suffix = "" if mode == "raw" else "_normalized"
                    a = full[f"ghks_{key}{suffix}"][:, face_map]
                    b = res[f"ghks_{key}{suffix}"]
                    dist = dist_f
                if mode == "normalized":  # x area: mean 1 on each mesh, free of the area change
                    a, b = a * mesh.total_area, b * cut.total_area
                rel = np.abs(b - a) / np.maximum(np.abs(a), 1e-300)
                for j, t in enumerate(ts):
                    meds = []
                    for lo, hi in zip(bins[:-1], bins[1:]):
                        sel = (dist >= lo) & (dist < hi)
                        meds.append(float(np.median(rel[j, sel])) if sel.any() else float("nan"))
                    reach = bins[0]
                    for i in range(len(meds)):
                        if not all(m < 0.05 for m in meds[i:] if np.isfinite(m)):
                            reach = bins[i + 1]
                    case["rows"].append({"signature": label, "mode": mode, "t": float(t),
                                         "t_index": j, "median_by_bin": meds,
                                         "reach": float(reach),
                                         "median_all": float(np.median(rel[j]))})
        out.append(case)
    return out


MODE_LABEL = {"raw": "raw kernels",
              "normalized": "normalized as the paper (HKS / heat trace, GHKS / ∫tr K1) × area"}


def table_d(cases, bins=(0.0, 0.05, 0.1, 0.2, 0.4, np.inf), mode="raw") -> str:
    names = [f"[{lo:g}, {hi:g})" for lo, hi in zip(bins[:-1], bins[1:])]
    lines = []
    for case in cases:
        ts = case["ts"]
        ev = "; ".join(f"{k_} {v:.4g}" for k_, v in case["lowest_evals"].items())
        lines += [f"**{case['case']}** ({MODE_LABEL[mode]}): {case['verts']} vertices, "
                  f"{case['cut']}, "
                  f"{case['verts_cut']} left ({case['area_ratio']:.1%} of the area), "
                  f"{case['boundary_verts']} on the new boundary. Distance to the new boundary in "
                  "units of √area; √t/√area = " + ", ".join(f"{x:.3f}" for x in
                                                           case["sqrt_t_over_L"]) + ".",
                  "", f"Lowest eigenvalues: {ev}.", "",
                  "Median relative change |s_cut − s_full| / |s_full| per distance bin; reach = "
                  "the distance beyond which every bin's median is < 5%.", ""]
        head = "| signature | t | " + " | ".join(names) + " | all points | reach |"
        lines += [head, "|" + "---|" * (len(names) + 4)]
        for r in case["rows"]:
            if r["mode"] != mode:
                continue
            lines.append(f"| {r['signature']} | {ts[r['t_index']]:.3g} | "
                         + " | ".join(f"{m:.3f}" for m in r["median_by_bin"])
                         + f" | {r['median_all']:.3f} | {r['reach']:g} |")
        lines.append("")
    return "\n".join(lines)


def summary_d(cases, mode="raw") -> str:
    """One line per signature: the reach at each t, and the median change near the boundary and
    at 0.1-0.2 √area from it, at the smallest and at the middle t."""
    lines = []
    for case in cases:
        ts = case["ts"]
        mid = len(ts) // 2
        lines += [f"**{case['case']}** ({MODE_LABEL[mode]}): reach (units of √area) at t = "
                  + ", ".join(f"{t:.3g}" for t in ts) + f"; median change at d < 0.05 and at "
                  f"0.1 ≤ d < 0.2, at the smallest t = {ts[0]:.3g} and the middle t = "
                  f"{ts[mid]:.3g}.", "",
                  "| signature | reach per t | near, t_min | 0.1-0.2, t_min | near, t_mid | "
                  "0.1-0.2, t_mid |", "|---|---|---|---|---|---|"]
        for label, _, _ in SIGNATURES_D:
            rs = [r for r in case["rows"] if r["signature"] == label and r["mode"] == mode]
            reach = ", ".join(f"{r['reach']:g}" for r in rs)
            m0, m = rs[0]["median_by_bin"], rs[mid]["median_by_bin"]
            lines.append(f"| {label} | {reach} | {m0[0]:.3f} | {m0[2]:.3f} | {m[0]:.3f} | "
                         f"{m[2]:.3f} |")
        lines.append("")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ main
def read_vts(path: Path) -> np.ndarray:
    return np.loadtxt(path, dtype=int).reshape(-1) - 1  # one-based in the files


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/meshes"))
    ap.add_argument("--out", type=Path, default=Path("experiments/out"))
    ap.add_argument("-k", type=int, default=100)
    ap.add_argument("--only", default="a,b,c,d,e")
    args = ap.parse_args(argv)
    out = args.out / "claims"
    out.mkdir(parents=True, exist_ok=True)
    D = args.data
    import jghks.mesh.shapes as shapes

    for which in args.only.split(","):
        t0 = time.perf_counter()
        if which == "a":
            meshes = {n: jghks.load_mesh(D / n) for n in (
                "closed/sphere.obj", "closed/spot_low_resolution.obj",
                "closed/koala_low_resolution.obj", "closed/spot.obj", "closed/bob_tri.obj",
                "closed/skull_low_resolution.obj", "closed/fertility.off",
                "poses/tosca/cat0.off")}
            meshes["square64"] = shapes.square(64)
            for n in ("boundary/demosthenes-low-res.obj", "boundary/camelhead.off",
                      "boundary/hand_lowres.obj"):
                meshes[n] = jghks.load_mesh(D / n)
            rows = claim_a(meshes, args.k)
            md = table_a(rows)
        elif which == "e":
            meshes = {n: jghks.load_mesh(D / n) for n in (
                "closed/spot.obj", "closed/koala_low_resolution.obj", "closed/bob_tri.obj",
                "closed/fertility.off", "poses/tosca/cat0.off",
                "boundary/demosthenes-low-res.obj", "boundary/camelhead.off",
                "boundary/hand_lowres.obj")}
            meshes["square64"] = shapes.square(64)
            rows = claim_e(meshes, args.k)
            md = table_e(rows)
        elif which == "b":
            meshes = {n: jghks.load_mesh(D / n) for n in (
                "closed/sphere.obj", "closed/spot.obj", "closed/koala_low_resolution.obj",
                "closed/torus.obj", "closed/bob_tri.obj", "closed/skull_low_resolution.obj",
                "closed/fertility.off", "closed/rocker-arm.obj",
                "boundary/demosthenes-low-res.obj", "boundary/hand_lowres.obj",
                "boundary/plane_holes.obj")}
            meshes["square64"] = shapes.square(64)
            rows = claim_b(meshes, args.k)
            md = table_b(rows)
        elif which == "c":
            tosca = D / "poses/tosca"
            cats = [(f"cat{i}", jghks.load_mesh(tosca / f"cat{i}.off"),
                     read_vts(tosca / "corres" / f"cat{i}.vts")) for i in range(11)]
            sc = D / "poses/sumner-cat"
            names = ["cat-reference"] + [f"cat-{i:02d}" for i in range(1, 10)]
            sumner = [(n, jghks.load_mesh(sc / f"{n}.obj")) for n in names]
            sumner = [(n, m, np.arange(m.n_verts)) for n, m in sumner]
            rows = claim_c({"TOSCA cat (cat0 vs cat1-10)": cats,
                            "Sumner cat (reference vs 01-09)": sumner}, args.k)
            md = table_c(rows)
        elif which == "d":
            cases = {}
            for n, frac in (("closed/spot.obj", 0.1), ("closed/spot.obj", 0.25),
                            ("closed/bob_tri.obj", 0.1), ("closed/koala_low_resolution.obj", 0.1)):
                m = jghks.load_mesh(D / n)
                center = int(np.argmax(m.verts[:, 0]))  # the side of the body (x is left-right)
                r = frac * np.sqrt(m.total_area)
                cases[f"{n}, disc r = {frac}·√area"] = (
                    m, cut_disc(m, center, r), f"geodesic disc of radius {frac}·√area around "
                    f"vertex {center} removed")
            m = jghks.load_mesh(D / "closed/spot.obj")
            cases["closed/spot.obj, half (x > 0)"] = (
                m, cut_halfspace(m, 0, 0.5), "the half x < middle of the bounding box removed "
                "(a cut along the left-right mirror plane)")
            cases["closed/spot.obj, front (z > 0.45)"] = (
                m, cut_halfspace(m, 2, 0.45), "the faces with z below 45% of the bounding box "
                "removed (a cut across the body, no mirror symmetry)")
            rows = claim_d(cases, args.k)
            md = (summary_d(rows, "raw") + "\n" + summary_d(rows, "normalized") + "\n"
                  + table_d(rows, mode="raw") + "\n" + table_d(rows, mode="normalized"))
        else:
            raise SystemExit(f"unknown claim {which!r}")
        secs = time.perf_counter() - t0
        md = f"# Claim ({which})\n\n{md}\n(k = {args.k}; {secs:.0f} s on this machine.)\n"
        print(md, flush=True)
        (out / f"claim_{which}.md").write_text(md)
        (out / f"claim_{which}.json").write_text(
            json.dumps({"rows": rows, "seconds": secs, "k": args.k}, indent=1, default=float))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
