"""Functional maps on TOSCA with HKS, WKS, GHKS and GWKS descriptors, against pyFM (issue 18).

For each test pair (shape 1 <- shape 2, both unit area), descriptors on each shape, then
``jghks.matching.fmaps``: the functional map (k = 35, descriptor preservation, resolvent Laplacian mask,
descriptor commutativity, orientation term, all weights 0.1 relative to descriptor preservation),
its point-to-point map, and ZoomOut to k = 110 in steps of 5 (jghks.matching.match.point_map).
Descriptors (jghks.matching.match), on one shared set of time scales / energies taken from the first
training shape's spectra: WKS (50 energies, pyFM's rule), HKS (16 t, log), GWKS and GHKS (four
invariants x 16 energies / t, averaged to vertices, log). ``fitted``: one weight per descriptor channel, fitted with optimistix (BFGS on log weights)
through the functional-map solve (descriptor and Laplacian terms: the closed form) to the
ground-truth maps of training pairs (cat, centaur), then used in the full energy. The peer: pyFM
1.3 on the same pairs in the same run, its quickstart settings (WKS, n_descr=100,
subsample_step=2, k_process=200, k_descr=128; fit K=35, w_descr=1, w_lap=0.1, w_dcomm=1,
w_orient=1; zoomout_refine nit=15, step=5).

Errors: geodesic distance on shape 1 (potpourri3d's heat method) between the mapped and the
true point, at ``--points`` ground-truth points per pair, in units of sqrt(area); "mirror": the
smaller of the errors against the true and the left-right mirrored ground truth; a pair "flips"
when the map is closer to the mirror than to the truth on average, and is "swapped" when its
mean error is more than twice its mirror-accepted mean error (limbs exchanged: a part of the
shape mapped to its mirror image, often the legs, without the whole map flipping). Prints tables and writes
OUT/fmaps.md, OUT/fmaps.json and figures into experiments/figures/.

    python experiments/fmaps.py [--data ../shared/meshes] [--pairs 12] [--points 1000]
        [--methods HKS,HKS+GHKS] [--no-pyfm] [--zoom-samples all,1000,2000]

All 67 TOSCA test pairs in two processes, each saving every pair as it finishes (a re-run skips
the pairs already saved), then the tables from the saved pairs:

    python experiments/fmaps.py --pairs 67 --pair-dir DIR --shard 0/2 &
    python experiments/fmaps.py --pairs 67 --pair-dir DIR --shard 1/2
    python experiments/fmaps.py --pairs 67 --pair-dir DIR --merge --name fmaps_all
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "experiments"))
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from matching import load_sumner, load_tosca, tosca_pairs  # noqa: E402

import jghks  # noqa: E402
from jghks.matching import fmaps  # noqa: E402
from jghks import matching as M  # noqa: E402
from jghks.matching.match import (
    ENERGY,
    K_EIG,
    K_FIT,
    Prepared,
    fmap_inputs,
    point_map,
    ZOOM_SAMPLES,
    shared_grids,
)

VARIANTS = {"WKS": ("wks",), "HKS": ("hks",), "GWKS": ("gwks",), "GHKS": ("ghks",),
            "WKS+GWKS": ("wks", "gwks"), "HKS+GHKS": ("hks", "ghks")}
FITTED = ("WKS+GWKS", "HKS+GHKS")


def prepare(shape, grids):
    from jghks.api.compute import spectra

    s0, s1 = spectra(shape.mesh, K_EIG)
    p = Prepared(shape.mesh, s0, s1, grids)
    p.shape = shape
    return p


def fit_weights(train, parts):
    """One weight per channel, fitted through the closed-form map to training ground truth."""
    import optimistix as optx

    data = []
    for p1, p2 in train:
        _, _, P1, P2, A, B = fmap_inputs(p1, p2, parts)
        T21 = np.zeros(p2.mesh.n_verts, np.int64)
        T21[p2.shape.gt] = p1.shape.gt
        truth = fmaps.map_from_pointwise(jnp.asarray(T21), P1, P2, p2.mass)
        data.append((A, B, p1.evals0[:K_FIT], p2.evals0[:K_FIT], truth))

    stacked = tuple(jnp.stack(x) for x in zip(*data))  # the pairs as one batch (vmap)

    def loss(theta, batch):
        w = jnp.exp(theta)

        def one(A, B, e1, e2, truth):
            C = fmaps.functional_map(A * w, B * w, e1, e2, fmaps.Energy(1.0, 0.1))
            return jnp.mean((C - truth) ** 2)

        return jnp.mean(jax.vmap(one)(*batch)) + 1e-3 * jnp.mean(theta ** 2)

    theta0 = jnp.zeros(data[0][0].shape[1])
    sol = optx.minimise(loss, optx.BFGS(rtol=1e-6, atol=1e-8), theta0, args=stacked,
                        max_steps=200, throw=False)
    return (jnp.exp(sol.value), float(loss(theta0, stacked)), float(loss(sol.value, stacked)))


PYFM = """
import sys, numpy as np
from pyFM.functional import FunctionalMapping
from pyFM.mesh import TriMesh
d = np.load(sys.argv[1])
model = FunctionalMapping(TriMesh(d["v1"], d["f1"]), TriMesh(d["v2"], d["f2"]))
model.preprocess(descr_type="WKS", n_descr=100, subsample_step=2, k_process=200, k_descr=128,
                 verbose=False)
model.fit(K=35, w_descr=1, w_lap=0.1, w_dcomm=1, w_orient=1, verbose=False)
p2p = model.get_p2p()
refined = model.zoomout_refine(nit=15, step=5, verbose=False)
np.savez(sys.argv[2], fmap=p2p, zoomout=model.get_p2p(FM=refined))
"""


def pyfm_map(s1, s2):
    """pyFM's maps for the pair, in a fresh interpreter (pyFM's nearest-neighbour search forks
    worker processes, which deadlocked once in this process, where JAX's threads run)."""
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        pair, out = Path(tmp) / "pair.npz", Path(tmp) / "maps.npz"
        np.savez(pair, v1=s1.mesh.verts, f1=s1.mesh.faces, v2=s2.mesh.verts, f2=s2.mesh.faces)
        subprocess.run([sys.executable, "-c", PYFM, str(pair), str(out)], check=True,
                       capture_output=True, timeout=900)
        with np.load(out) as maps:
            return maps["fmap"], maps["zoomout"]


def swapped(err, sym) -> bool:
    """A pair's map swaps (a part of) left and right: its mean error is more than twice its
    mean error with the mirror accepted."""
    return bool(np.mean(err) > 2.0 * np.mean(sym))


def errors(p2p_21, s2, rows, dist, dist_sym):
    pred = p2p_21[s2.gt[rows]]
    err = dist[np.arange(len(rows)), pred]
    sym = None if dist_sym is None else np.minimum(err, dist_sym[np.arange(len(rows)), pred])
    flip = None if dist_sym is None else bool(dist_sym[np.arange(len(rows)), pred].mean()
                                              < err.mean())
    return err, sym, flip


def save_pair(path: Path, acc) -> None:
    """The last pair's errors of every method (written to a temporary name, then renamed)."""
    data = {}
    for m, by in acc.items():
        for z, (e, s, f) in by.items():
            data[f"{m}|{z}|err"] = e[-1]
            if s[-1] is not None:
                data[f"{m}|{z}|sym"], data[f"{m}|{z}|flip"] = s[-1], np.array(f[-1])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez(tmp, **data)
    tmp.replace(path)


def load_pair(path: Path, acc) -> None:
    with np.load(path) as data:
        for m, by in acc.items():
            for z, (e, s, f) in by.items():
                e.append(data[f"{m}|{z}|err"])
                has = f"{m}|{z}|sym" in data.files
                s.append(data[f"{m}|{z}|sym"] if has else None)
                f.append(bool(data[f"{m}|{z}|flip"]) if has else None)


def summary(errs, syms, flips):
    e = np.concatenate(errs)
    out = {"mean_err": float(e.mean()), "within_0.05": float((e < 0.05).mean()),
           "auc": M.curve_area(M.error_curve(e)), "curve": M.error_curve(e).tolist()}
    if syms and all(s is not None for s in syms):
        s = np.concatenate(syms)
        out |= {"mean_err_mirror": float(s.mean()), "within_0.05_mirror": float((s < 0.05).mean()),
                "auc_mirror": M.curve_area(M.error_curve(s)), "flips": int(sum(flips)),
                "swaps": int(sum(swapped(e_, s_) for e_, s_ in zip(errs, syms)))}
    return out


def main(argv=None) -> int:
    # the script's own process only: at import time (the tests import this module) it switched
    # every later test of the suite to float64
    jax.config.update("jax_enable_x64", True)
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "meshes")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "results")
    ap.add_argument("--pairs", type=int, default=12, help="test pairs (every n-th of the list)")
    ap.add_argument("--train-pairs", type=int, default=6)
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--no-pyfm", action="store_true")
    ap.add_argument("--methods", default=None, metavar="A,B",
                    help="only these methods (names as in the tables, e.g. HKS,HKS+GHKS; "
                         "default: every variant, fitted and pyFM)")
    ap.add_argument("--transfer", default=None, metavar="A,B",
                    help="only draw a texture carried from shape A to shape B through our map "
                         "(HKS, ZoomOut) and pyFM's, into experiments/figures/fmaps_transfer.png")
    ap.add_argument("--sumner", action="store_true",
                    help="test on Sumner's cat poses (cat-01 against each other pose; ground "
                         "truth: the shared vertex order, no mirror) instead of TOSCA")
    ap.add_argument("--pair-dir", type=Path, default=None,
                    help="save each pair's errors here as it finishes (and skip pairs saved)")
    ap.add_argument("--shard", default=None, metavar="I/N",
                    help="only the test pairs i with i %% N == I (with --pair-dir)")
    ap.add_argument("--name", default="fmaps",
                    help="stem of the tables and figures (default fmaps)")
    ap.add_argument("--merge", action="store_true",
                    help="no computation: the tables and figures from --pair-dir's pairs")
    ap.add_argument("--zoom-samples", default=None, metavar="N,M",
                    help="ZoomOut's intermediate steps on N farthest-point samples per shape "
                         "('all': every vertex); several values: each method once per value, "
                         "named 'METHOD zs=N' (default: match.ZOOM_SAMPLES, names unchanged)")
    ap.add_argument("--partial", choices=["hole", "half"], default=None,
                    help="cut the second shape of every test pair (a geodesic hole of radius "
                         "0.2, or half of it by a plane), as experiments/matching.py does")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    shapes = load_tosca(args.data, {"cat", "centaur", "dog", "horse", "wolf"})
    if args.transfer:
        return transfer_figure(shapes, *args.transfer.split(","))
    test_all = tosca_pairs(args.data, {"dog", "horse", "wolf"})
    test = test_all[:: max(1, len(test_all) // args.pairs)][: args.pairs]
    if args.sumner:
        shapes |= load_sumner(args.data)
        test = [("sumner-cat-01", f"sumner-cat-{i:02d}") for i in range(2, 10)][: args.pairs]
    train_all = tosca_pairs(args.data, {"cat", "centaur"})
    train = train_all[:: max(1, len(train_all) // args.train_pairs)][: args.train_pairs]
    cache: dict[str, Prepared] = {}
    from jghks.api.compute import spectra

    grids: list = []  # the shared grids, from the first training shape, when first needed
    # (a --merge computes nothing)

    def prep(name):
        if not grids:
            grids.append(shared_grids(*spectra(shapes[train[0][0]].mesh, K_EIG)))
        if name not in cache:
            cache[name] = prepare(shapes[name], grids[0])
        return cache[name]

    shard = (0, 1) if args.shard is None else tuple(int(x) for x in args.shard.split("/"))
    if (args.shard or args.merge) and args.pair_dir is None:
        ap.error("--shard and --merge need --pair-dir")
    methods = [*VARIANTS, *(f"{n} fitted" for n in FITTED)] + ([] if args.no_pyfm else ["pyFM"])
    if args.methods:
        unknown = set(args.methods.split(",")) - set(methods)
        if unknown:
            ap.error(f"--methods: unknown {sorted(unknown)}; choose among {methods}")
        methods = [m for m in methods if m in args.methods.split(",")]
    zs = {None: ZOOM_SAMPLES} if args.zoom_samples is None else {
        f"zs={v}": None if v == "all" else int(v) for v in args.zoom_samples.split(",")}
    runs = {(m if tag is None else f"{m} {tag}"): (m, n) for m in methods
            for tag, n in (zs.items() if m != "pyFM" else {None: None}.items())}
    fitted = {}
    for name in FITTED if not args.merge else ():
        if f"{name} fitted" not in methods:
            continue
        w, before, after = fit_weights([(prep(a), prep(b)) for a, b in train], VARIANTS[name])
        fitted[name] = w
        print(f"fitted {name}: loss {before:.4g} -> {after:.4g}", flush=True)
    acc = {m: {z: ([], [], []) for z in ("fmap", "zoomout")} for m in runs}
    geo = jghks.geodesics.default_method()
    done = []
    for i, (a, b) in enumerate(test):
        saved = args.pair_dir / f"{i:03d}-{a}-{b}.npz" if args.pair_dir else None
        if saved is not None and saved.exists():
            load_pair(saved, acc)
            done.append(test[i])
            continue
        if args.merge or i % shard[1] != shard[0]:
            continue
        s1, s2 = shapes[a], shapes[b]
        rng = np.random.default_rng([0, i])  # the pair's own points, whatever else runs
        rows = np.sort(rng.choice(len(s1.gt), min(args.points, len(s1.gt)), replace=False))
        if args.partial:
            s2, b = cut(s2, args.partial, seed=i), f"{b}-{args.partial}{i}"  # a cut per pair
            shapes[b] = s2
            rows = rows[s2.gt[rows] >= 0]  # the ground-truth points the cut kept
        solver = geo.solver(s1.mesh)
        dist = solver.from_each(s1.gt[rows])
        dist_sym = None if s1.sym is None else solver.from_each(s1.sym[rows])
        for m, (method, samples) in runs.items():
            t = time.perf_counter()
            if method == "pyFM":
                maps = pyfm_map(s1, s2)
            else:
                base = method.removesuffix(" fitted")
                maps = point_map(prep(a), prep(b), VARIANTS[base], fitted.get(base) if
                                 method.endswith("fitted") else None, samples=samples)
            for z, p2p in zip(("fmap", "zoomout"), maps):
                e, s, f = errors(p2p, s2, rows, dist, dist_sym)
                for lst, x in zip(acc[m][z], (e, s, f)):
                    lst.append(x)
            print(f"{a}<-{b} {m}: {acc[m]['zoomout'][0][-1].mean():.4f} "
                  f"({time.perf_counter() - t:.1f} s)", flush=True)
        if saved is not None:
            save_pair(saved, acc)
        done.append(test[i])  # the pair's name as listed (b may be renamed by a cut)
    if args.shard and not args.merge:
        print(f"shard {args.shard}: pairs saved in {args.pair_dir}; --merge makes the tables")
        return 0
    test = done  # the pairs whose errors are in acc, in the list's order
    results = {m: {z: summary(*acc[m][z]) for z in acc[m]} for m in runs}
    meta = {"test_pairs": test, "train_pairs": train, "points": args.points,
            "partial": args.partial, "seconds": time.perf_counter() - t_start,
            "energy": ENERGY._asdict(), "zoom_samples": {m: n for m, (_, n) in runs.items()}}
    stem = args.name + (f"_{args.partial}" if args.partial else "") + ("_sumner" if args.sumner
                                                                     else "")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{stem}.json").write_text(json.dumps({"meta": meta, "results": results},
                                                      indent=1))
    text = table(results, meta)
    print(text)
    (args.out / f"{stem}.md").write_text(text)
    what = (("Sumner's cat poses" if args.sumner else "TOSCA test pairs")
            + (f", second shape cut ({args.partial})" if args.partial else ""))
    plot_curves(results, ROOT / "experiments" / "figures" / f"{stem}_curves.png", what)
    return 0


def transfer_figure(shapes, a: str, b: str) -> int:
    """A checker texture on shape a, carried to b through our map and pyFM's (the way papers
    show a map: seams, stretch and flips are visible at a glance)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    from jghks.cli.render import draw_surface, face_values, view_basis
    from jghks.api.compute import spectra

    s1, s2 = shapes[a], shapes[b]
    grids = shared_grids(*spectra(s1.mesh, K_EIG))
    ours = point_map(prepare(s1, grids), prepare(s2, grids), ("hks",))[1]
    peer = pyfm_map(s1, s2)[1]
    x = s1.mesh.verts - s1.mesh.verts.mean(axis=0)
    texture = np.sin(16 * x[:, 0]) * np.sin(16 * x[:, 1]) * np.sin(16 * x[:, 2])
    geo = jghks.geodesics.default_method().solver(s1.mesh)
    rows = np.arange(0, len(s1.gt), 5)
    dist = geo.from_each(s1.gt[rows])
    panels = [(s1.mesh, texture, f"{a}: the texture")]
    for name, p2p in (("jghks (HKS, ZoomOut)", ours), ("pyFM (WKS, ZoomOut)", peer)):
        err = dist[np.arange(len(rows)), p2p[s2.gt[rows]]].mean()
        panels.append((s2.mesh, texture[p2p], f"{b} through {name}\nmean error {err:.3f}"))
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.4))
    cmap, norm = matplotlib.colormaps["RdYlBu_r"], Normalize(-1, 1)
    for ax, (mesh, values, title) in zip(axes, panels):
        draw_surface(ax, mesh.verts, mesh.faces, face_values(values, mesh.faces), norm, cmap,
                     view_basis(mesh.verts, elevation=10))
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    path = ROOT / "experiments" / "figures" / "fmaps_transfer.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    print(f"wrote {path}")
    return 0


def cut(shape, how: str, seed: int):
    """The shape cut by experiments/matching.py's rule, its ground truth renumbered (-1 where
    the point was cut away)."""
    import dataclasses

    from matching import cut_shape

    mesh, vmap = cut_shape(shape, how, seed)
    inverse = np.full(shape.mesh.n_verts, -1)
    inverse[np.asarray(vmap)] = np.arange(len(vmap))
    return dataclasses.replace(shape, name=f"{shape.name}-{how}", mesh=mesh,
                               gt=inverse[shape.gt], sym=None)


def table(results, meta) -> str:
    lines = [f"Test pairs ({len(meta['test_pairs'])}): "
             + ", ".join(f"{a}-{b}" for a, b in meta["test_pairs"]),
             f"{meta['points']} ground-truth points per pair; errors in sqrt(area).", "",
             "Flipped: closer to the mirrored ground truth than to the true one on average; "
             "swapped: mean error more than twice the mirror-accepted one.", "",
             "| method | map | mean err | within 0.05 | AUC | mirror: mean err | within 0.05 | "
             "AUC | flipped pairs | swapped pairs |", "|---|---|---|---|---|---|---|---|---|---|"]
    for m, by in results.items():
        for z, r in by.items():
            lines.append(f"| {m} | {z} | {r['mean_err']:.4f} | {r['within_0.05']:.3f} | "
                         f"{r['auc']:.3f} | {r.get('mean_err_mirror', float('nan')):.4f} | "
                         f"{r.get('within_0.05_mirror', float('nan')):.3f} | "
                         f"{r.get('auc_mirror', float('nan')):.3f} | {r.get('flips', '-')} | "
                         f"{r.get('swaps', '-')} |")
    return "\n".join(lines) + "\n"


def plot_curves(results, path: Path, what: str = "TOSCA test pairs") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, z in zip(axes, ("fmap", "zoomout")):
        for m, by in results.items():
            ax.plot(M.EPSILONS, by[z]["curve"], label=m, lw=2.2 if m == "pyFM" else 1.4,
                    ls="--" if m == "pyFM" else "-")
        ax.set_title(f"{what}, {'after ZoomOut' if z == 'zoomout' else 'functional map'}")
        ax.set_xlabel("geodesic error / sqrt(area)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("fraction of points")
    axes[1].legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
