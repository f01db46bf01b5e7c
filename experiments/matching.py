"""Matching with HKS and GHKS descriptors, uniform and fitted time-scale weights (issue 6).

    python experiments/matching.py --data ../shared/meshes --out experiments/out/matching

Full shapes: TOSCA (Ren et al. remeshing, ~5k vertices), within-class test pairs of
``test_pairs.txt``, ground truth ``corres/*.vts`` (and ``*.sym.vts`` for the left-right
symmetric match); weights are fitted on the classes in ``--train`` (default cat, centaur) and
every number is measured on the other classes (dog, horse, wolf) and on the Sumner cat (identity
ground truth), never on a training pair.

Partial shapes (the paper's open question): each test shape is cut twice, a geodesic hole
(radius 0.2 on the unit-area shape, about a tenth of it) and a half (the side of the plane
through the centroid normal to the first principal axis), with the vertex map to the whole
shape kept. Settings: hole -> full, half -> full, hole -> half (partial -> partial). On a cut
mesh the HKS comes with Neumann or Dirichlet conditions and the GHKS with absolute or relative
ones; the full target is closed, where those coincide.

Descriptors: log of the HKS and of the four GHKS invariants (face values averaged to
vertices), at 16 time scales shared by every shape (Sun et al. rule on the unit-area cat0),
standardized per channel with statistics of the training shapes. Shapes are scaled to unit
area. Spectra: k = 100 pairs (``--k``). Errors are geodesic (heat method on our operators) on the
whole target, divided by sqrt(area) = 1 (Princeton protocol, eps in [0, 0.25]).

Outputs in --out: full.md, partial.md, results.json, curves_full.png, curves_partial.png,
weights.png; descriptor caches in --out/cache (re-runs reuse them).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


@dataclasses.dataclass
class Shape:
    name: str
    cls: str
    mesh: object  # jghks.Mesh, unit area
    gt: np.ndarray  # (r,) vertex ids; row k of every shape of a class is the same point
    sym: np.ndarray | None  # (r,) the left-right mirrored ground truth, if known


def unit_area(mesh):
    import jghks

    c = mesh.verts.mean(axis=0)
    return jghks.Mesh.from_arrays((mesh.verts - c) / np.sqrt(mesh.total_area), mesh.faces,
                                  name=mesh.name)


def load_tosca(data: Path, classes) -> dict[str, Shape]:
    import jghks

    root = data / "poses" / "tosca"
    shapes = {}
    for path in sorted(root.glob("*.off")):
        name = path.stem
        cls = name.rstrip("0123456789")
        if cls not in classes:
            continue
        gt = np.loadtxt(root / "corres" / f"{name}.vts", dtype=np.int64) - 1  # files: 1-based
        sym_path = root / "corres" / f"{name}.sym.vts"
        sym = np.loadtxt(sym_path, dtype=np.int64) - 1 if sym_path.exists() else None
        shapes[name] = Shape(name, cls, unit_area(jghks.load_mesh(path)), gt, sym)
    return shapes


def load_sumner(data: Path) -> dict[str, Shape]:
    import jghks

    root = data / "poses" / "sumner-cat"
    shapes = {}
    for path in sorted(root.glob("*.obj")):
        mesh = unit_area(jghks.load_mesh(path))
        shapes[f"sumner-{path.stem}"] = Shape(f"sumner-{path.stem}", "sumner-cat", mesh,
                                              np.arange(mesh.n_verts), None)
    return shapes


def tosca_pairs(data: Path, classes) -> list[tuple[str, str]]:
    pairs = []
    for line in (data / "poses" / "tosca" / "test_pairs.txt").read_text().split("\n"):
        if line.strip():
            a, b = line.split()
            if a.rstrip("0123456789") in classes:
                pairs.append((a, b))
    return pairs


# ---------------------------------------------------------------------- descriptors
BCS = {"N": ("neumann", "absolute"), "D": ("dirichlet", "relative")}


def descriptors(mesh, k: int, ts, cache: Path | None) -> dict[str, np.ndarray]:
    """{'hks_N', 'ghks_abs', 'hks_D', 'ghks_rel'} (v, c) log descriptors; on a closed mesh the
    two boundary conditions are the same operator, so they are computed once."""
    from jghks.bridge.descriptors import mesh_descriptors
    from jghks.kernels.descriptors import to_numpy
    from jghks.api.compute import mesh_hash, spectra

    key = hashlib.sha256(f"{mesh_hash(mesh)}-{k}-{np.asarray(ts).tobytes().hex()}".encode())
    path = cache / f"{mesh.name}-{key.hexdigest()[:16]}.npz" if cache else None
    if path and path.exists():
        with np.load(path) as f:
            return {name: f[name] for name in f.files}
    out = {}
    for tag, (bc0, bc1) in BCS.items():
        if tag == "D" and mesh.n_boundary_loops == 0:
            out["hks_D"], out["ghks_rel"] = out["hks_N"], out["ghks_abs"]
            break
        s0, s1 = spectra(mesh, k, bc0=bc0, bc1=bc1)
        d = to_numpy(mesh_descriptors(mesh, s0, s1, ts))
        out[f"hks_{tag}"] = d["hks"]
        out["ghks_abs" if tag == "N" else "ghks_rel"] = d["ghks"]
    if path:
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **out)
        os.replace(tmp, path)
    return out


FULL_VARIANTS = {"HKS": ("hks_N",), "GHKS": ("ghks_abs",), "HKS+GHKS": ("hks_N", "ghks_abs")}
PARTIAL_VARIANTS = {
    "HKS Neumann": ("hks_N",), "HKS Dirichlet": ("hks_D",),
    "GHKS absolute": ("ghks_abs",), "GHKS relative": ("ghks_rel",),
    "HKS-N + GHKS-abs": ("hks_N", "ghks_abs"), "HKS-D + GHKS-rel": ("hks_D", "ghks_rel"),
}


def stack(d: dict, parts) -> np.ndarray:
    return np.concatenate([d[p] for p in parts], axis=1)


# ---------------------------------------------------------------------- cuts
def cut_shape(shape: Shape, how: str, seed: int):
    """(cut mesh, vertex map to the shape) for how = 'hole' or 'half'."""
    from jghks.geodesics import keep_halfspace, remove_disc

    mesh = shape.mesh
    if how == "hole":
        rng = np.random.default_rng(seed)
        centre = int(shape.gt[rng.integers(len(shape.gt))])
        cut, vmap = remove_disc(mesh, centre, 0.2)
    else:
        x = mesh.verts - mesh.verts.mean(axis=0)
        axis = np.linalg.svd(x, full_matrices=False)[2][0]
        cut, vmap = keep_halfspace(mesh, mesh.verts.mean(axis=0), axis)
    cut = dataclasses.replace(cut, name=f"{shape.name}-{how}") if hasattr(cut, "name") else cut
    return cut, vmap


# ---------------------------------------------------------------------- evaluation
def evaluate(DA, DB, w, q, t_true, geo_rows, sym_rows, b_map=None):
    """Match the query rows q of DA against every row of DB.

    t_true: the true target ids (in DB's numbering); geo_rows / sym_rows: (len(q), n_full)
    geodesic distances on the whole target from the true / mirrored match; b_map maps DB's ids
    to the whole target's (None: the same)."""
    from jghks import matching as M

    ranks = M.true_match_ranks(DA[q], DB, w, t_true)
    nn = M.nearest_neighbours(DA[q], DB, w)
    pred = nn if b_map is None else b_map[nn]
    err = geo_rows[np.arange(len(q)), pred]
    err_sym = None if sym_rows is None else np.minimum(err, sym_rows[np.arange(len(q)), pred])
    return ranks, err, err_sym


def summarize(ranks, errs, errs_sym) -> dict:
    from jghks import matching as M

    r, e = np.concatenate(ranks), np.concatenate(errs)
    out = {"n": int(len(r)), "top1": float((r == 0).mean()), "top10": float((r < 10).mean()),
           "auc": M.curve_area(M.error_curve(e)), "mean_err": float(e.mean()),
           "curve": M.error_curve(e).tolist()}
    if errs_sym and all(x is not None for x in errs_sym):
        es = np.concatenate(errs_sym)
        out["auc_sym"] = M.curve_area(M.error_curve(es))
        out["curve_sym"] = M.error_curve(es).tolist()
    return out


class Geodesics:
    """Rows of geodesic distances on whole targets, from the sampled ground-truth points."""

    def __init__(self):
        self._rows = {}

    def rows(self, shape: Shape, rows: np.ndarray, sym: bool = False):
        from jghks.geodesics import default_method

        key = (shape.name, sym)
        if key not in self._rows:  # potpourri3d's heat method where installed (more accurate)
            ids = (shape.sym if sym else shape.gt)[rows]
            self._rows[key] = default_method().solver(shape.mesh).from_each(ids)
        return self._rows[key]


def fit(train_pairs, stats, parts, seed, n_hard=0):
    """Fitted weights for one descriptor variant (training pairs: (dA, dB, ia, ib))."""
    from jghks import matching as M

    data = [((stack(a, parts) - stats[0]) / stats[1], (stack(b, parts) - stats[0]) / stats[1],
             ia, ib) for a, b, ia, ib in train_pairs]
    # about 4000 anchors in all, 63 negatives each, as candidate ids into the stacked target
    # descriptors (the loss gathers them in blocks, so no (anchors, candidates, channels) array)
    per_pair = max(16, 4000 // max(1, len(data)))
    train = M.training_set(data, n_anchors=per_pair, n_negatives=63, seed=seed, n_hard=n_hard)
    sol = M.fit_time_weights(train, reg=1e-3, rtol=1e-6, atol=1e-8, max_steps=1000)
    return np.asarray(M.fitted_weights(sol)), M.converged(sol), int(sol.stats["num_steps"])


def channel_stats(descs, parts):
    x = np.concatenate([stack(d, parts) for d in descs], axis=0)
    s = x.std(axis=0)
    return x.mean(axis=0), np.where(s > 0, s, 1.0)


def run(train: dict[str, Shape], test: dict[str, Shape], train_pairs, test_pairs, *, k: int,
        n_times: int, n_queries: int, cache: Path | None, seed: int = 0,
        partial_train: int = 8, n_hard: int = 0, log=print) -> dict:
    """The whole experiment on given shapes and pairs; returns every number (see main)."""
    import jax.numpy as jnp

    import jghks
    from jghks import matching as M

    t_start = time.perf_counter()
    ref = next(iter(train.values()))
    s0 = jghks.spectrum0(ref.mesh, k)
    ts = np.asarray(jghks.time_scales(jnp.asarray(s0.evals), n_times))
    every = {**train, **test}
    desc = {}
    for name, shape in every.items():
        t = time.perf_counter()
        desc[name] = descriptors(shape.mesh, k, ts, cache)
        log(f"  descriptors {name}: {time.perf_counter() - t:.1f} s")
    rng = np.random.default_rng(seed)
    n_rows = min(len(s.gt) for s in every.values())
    rows = np.sort(rng.choice(n_rows, size=min(n_queries, n_rows), replace=False))
    geo = Geodesics()
    results = {"ts": ts.tolist(), "k": k, "n_queries": len(rows), "full": {}, "partial": {},
               "weights": {}}

    # --- full shapes
    full_train = [(desc[a], desc[b], train[a].gt, train[b].gt) for a, b in train_pairs]
    for vname, parts in FULL_VARIANTS.items():
        stats = channel_stats([desc[n] for n in train], parts)
        w_fit, ok, steps = fit(full_train, stats, parts, seed, n_hard)
        results["weights"][f"full/{vname}"] = {"w": w_fit.tolist(), "parts": parts,
                                               "converged": ok, "steps": steps}
        for wname, w in (("uniform", M.uniform_weights(len(w_fit))), ("fitted", w_fit)):
            by_set = {}
            for a, b in test_pairs:
                A, B = test[a], test[b]
                DA = (stack(desc[a], parts) - stats[0]) / stats[1]
                DB = (stack(desc[b], parts) - stats[0]) / stats[1]
                out = evaluate(DA, DB, np.asarray(w), A.gt[rows], B.gt[rows], geo.rows(B, rows),
                               geo.rows(B, rows, sym=True) if B.sym is not None else None)
                by_set.setdefault(A.cls if A.cls == "sumner-cat" else "tosca", []).append(out)
            for set_name, outs in by_set.items():
                results["full"][f"{set_name}/{vname}/{wname}"] = summarize(*zip(*outs))
        log(f"  full {vname}: fitted in {steps} steps (converged: {ok})")

    # --- partial shapes
    cuts = {}
    by_class: dict[str, list[str]] = {}
    for n, sh in train.items():
        by_class.setdefault(sh.cls, []).append(n)
    per_class = max(1, partial_train // max(1, len(by_class)))
    train_cut_names = [n for names in by_class.values() for n in names[:per_class]]
    tosca_test = [n for n, s in test.items() if s.cls != "sumner-cat"]
    for name in train_cut_names + tosca_test:
        shape = every[name]
        for how in ("hole", "half"):
            t = time.perf_counter()
            seed_name = int(hashlib.sha256(name.encode()).hexdigest()[:8], 16)
            mesh, vmap = cut_shape(shape, how, seed_name)
            inv = np.full(shape.mesh.n_verts, -1)
            inv[vmap] = np.arange(len(vmap))
            cuts[(name, how)] = (mesh, vmap, inv, descriptors(mesh, k, ts, cache))
            log(f"  {how} of {name}: {mesh.n_verts} vertices, {mesh.n_boundary_loops} boundary "
                f"loop(s), {time.perf_counter() - t:.1f} s")

    def partial_pair(a: str, b: str | None, how_a: str, how_b: str | None, shapes, vname_parts):
        """Queries on the cut of a, targets on b (whole when how_b is None, else its cut)."""
        parts_a, parts_b_full = vname_parts
        A, B = shapes[a], shapes[b]
        _, _, inv_a, d_a = cuts[(a, how_a)]
        qa = inv_a[A.gt[rows]]
        if how_b is None:
            d_b, b_map, tb = desc[b], None, B.gt[rows]
            keep = qa >= 0
        else:
            _, b_map, inv_b, d_b = cuts[(b, how_b)]
            tb = inv_b[B.gt[rows]]
            keep = (qa >= 0) & (tb >= 0)
        return d_a, d_b, qa, tb, keep, b_map, parts_b_full

    settings = {"hole -> full": ("hole", None), "half -> full": ("half", None),
                "hole -> half": ("hole", "half")}
    for vname, parts in PARTIAL_VARIANTS.items():
        # the whole target is closed: its 'D'/'rel' descriptors equal the 'N'/'abs' ones
        train_descs = [desc[n] for n in train] + [cuts[(n, h)][3] for n in train_cut_names
                                                  for h in ("hole", "half")]
        stats = channel_stats(train_descs, parts)
        tr = []
        for a, b in train_pairs:
            if a not in train_cut_names:
                continue
            for how in ("hole", "half"):
                _, _, inv_a, d_a = cuts[(a, how)]
                qa = inv_a[train[a].gt]
                keep = qa >= 0
                tr.append((d_a, desc[b], qa[keep], train[b].gt[keep]))
        w_fit, ok, steps = fit(tr, stats, parts, seed, n_hard)
        results["weights"][f"partial/{vname}"] = {"w": w_fit.tolist(), "parts": parts,
                                                  "converged": ok, "steps": steps}
        for wname, w in (("uniform", M.uniform_weights(len(w_fit))), ("fitted", w_fit)):
            for sname, (how_a, how_b) in settings.items():
                outs = []
                for a, b in test_pairs:
                    if a not in tosca_test:
                        continue
                    d_a, d_b, qa, tb, keep, b_map, _ = partial_pair(a, b, how_a, how_b, test,
                                                                    (parts, parts))
                    DA = (stack(d_a, parts) - stats[0]) / stats[1]
                    DB = (stack(d_b, parts) - stats[0]) / stats[1]
                    B = test[b]
                    g = geo.rows(B, rows)[keep]
                    gs = geo.rows(B, rows, sym=True)[keep] if B.sym is not None else None
                    outs.append(evaluate(DA, DB, np.asarray(w), qa[keep], tb[keep], g, gs,
                                         b_map))
                results["partial"][f"{sname}/{vname}/{wname}"] = summarize(*zip(*outs))
        log(f"  partial {vname}: fitted in {steps} steps (converged: {ok})")
    results["seconds"] = time.perf_counter() - t_start
    return results


# ---------------------------------------------------------------------- reports
def table(results: dict, section: str) -> str:
    lines = ["| set | descriptor | weights | top-1 | top-10 | AUC (eps<=0.25) | AUC, symmetric "
             "accepted | mean error |", "|---|---|---|---|---|---|---|---|"]
    for key, r in results[section].items():
        s, v, w = key.split("/")
        sym = f"{r['auc_sym']:.3f}" if "auc_sym" in r else "n/a"
        lines.append(f"| {s} | {v} | {w} | {r['top1']:.3f} | {r['top10']:.3f} | {r['auc']:.3f} "
                     f"| {sym} | {r['mean_err']:.3f} |")
    return "\n".join(lines)


def plot_curves(results: dict, section: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jghks.matching import EPSILONS

    sets = sorted({key.split("/")[0] for key in results[section]})
    fig, axes = plt.subplots(1, len(sets), figsize=(4.6 * len(sets), 4), squeeze=False)
    variants = list(dict.fromkeys(key.split("/")[1] for key in results[section]))
    colors = dict(zip(variants, plt.cm.tab10.colors))
    for ax, s in zip(axes[0], sets):
        for key, r in results[section].items():
            ks, v, w = key.split("/")
            if ks == s:
                ax.plot(EPSILONS, r["curve"], color=colors[v], ls="-" if w == "fitted" else "--",
                        label=f"{v} ({w})")
        ax.set_title(s)
        ax.set_xlabel("geodesic error / sqrt(area)")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("fraction of matches")
    axes[0][-1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_weights(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jghks.kernels.descriptors import channel_labels

    ts = np.asarray(results["ts"])
    T = len(ts)
    keys = list(results["weights"])
    fig, axes = plt.subplots(2, (len(keys) + 1) // 2, figsize=(3.6 * ((len(keys) + 1) // 2), 6),
                             squeeze=False)
    for ax, key in zip(axes.ravel(), keys):
        entry = results["weights"][key]
        w = np.asarray(entry["w"])
        labels = []
        for part in entry["parts"]:
            labels += channel_labels(part.split("_")[0], T)
        groups = list(dict.fromkeys(name for name, _ in labels))
        for g in groups:
            idx = [i for i, (name, _) in enumerate(labels) if name == g]
            ax.semilogx(ts, w[idx], marker=".", label=g.replace("ghks_", "GHKS "))
        ax.set_title(key, fontsize=9)
        ax.set_xlabel("t")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(keys):]:
        ax.axis("off")
    fig.suptitle("fitted weights w_t (uniform = 1 / channels)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared" / "meshes")
    ap.add_argument("--out", type=Path, default=HERE / "out" / "matching")
    ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--times", type=int, default=16)
    ap.add_argument("--queries", type=int, default=1000, help="ground-truth rows per pair")
    ap.add_argument("--train", default="cat,centaur")
    ap.add_argument("--test", default="dog,horse,wolf")
    ap.add_argument("--no-sumner", action="store_true")
    ap.add_argument("--hard", type=int, default=0,
                    help="hard negatives (of 63) per training anchor (default 0: all random)")
    args = ap.parse_args(argv)

    import warnings

    import jax

    from jghks import HodgeFallbackWarning

    jax.config.update("jax_enable_x64", True)  # a script: the library never does this
    train_cls, test_cls = args.train.split(","), args.test.split(",")
    if set(train_cls) & set(test_cls):
        print("--train and --test must not share a class", file=sys.stderr)
        return 2
    (args.out / "cache").mkdir(parents=True, exist_ok=True)
    # Obtuse triangles make the circumcentric star non-positive on some poses: jghks then uses
    # the mixed star (hodge0="auto") and warns; once per mesh would drown the log.
    warnings.filterwarnings("ignore", category=HodgeFallbackWarning)
    t = time.perf_counter()
    train = load_tosca(args.data, train_cls)
    test = load_tosca(args.data, test_cls)
    test_pairs = tosca_pairs(args.data, test_cls)
    if not args.no_sumner:
        sumner = load_sumner(args.data)
        test.update(sumner)
        test_pairs += [("sumner-cat-reference", n) for n in sumner if n != "sumner-cat-reference"]
    train_pairs = tosca_pairs(args.data, train_cls)
    print(f"{len(train)} training shapes ({len(train_pairs)} pairs), {len(test)} test shapes "
          f"({len(test_pairs)} pairs)", flush=True)
    res = run(train, test, train_pairs, test_pairs, k=args.k, n_times=args.times,
              n_queries=args.queries, cache=args.out / "cache", n_hard=args.hard,
              log=lambda m: print(m, flush=True))
    res["seconds_total"] = time.perf_counter() - t
    res["setup"] = {"train": train_cls, "test": test_cls, "k": args.k, "times": args.times,
                    "queries": args.queries, "hard_negatives": args.hard}
    full, partial = table(res, "full"), table(res, "partial")
    (args.out / "full.md").write_text(full + "\n")
    (args.out / "partial.md").write_text(partial + "\n")
    (args.out / "results.json").write_text(json.dumps(res, indent=1))
    plot_curves(res, "full", args.out / "curves_full.png")
    plot_curves(res, "partial", args.out / "curves_partial.png")
    plot_weights(res, args.out / "weights.png")
    print("\n## Full shapes\n\n" + full + "\n\n## Partial shapes\n\n" + partial)
    print(f"\n{res['seconds_total']:.0f} s; outputs in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
