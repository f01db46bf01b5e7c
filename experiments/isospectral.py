"""Shape from spectrum with the differentiable spectra (jghks.diff), and what a gradient costs.

(a) Deform a mesh so that its first Delta0 eigenvalues match a target's of the same
    connectivity: an icosphere towards an ellipsoid; then a flat square (boundary) towards a
    bumped square with Delta0 eigenvalues alone and with Delta0 + Delta1 eigenvalues. Adam on
    the relative eigenvalue misfit plus a smoothness penalty on the displacement; the centroid
    and the area are held fixed (the area to the target's, which Weyl's law reads off the
    spectrum). Reported against iterations: the eigenvalue error and a geometric distance to the
    target (symmetric mean nearest-neighbour distance after the best principal-axes alignment:
    a spectrum cannot tell mirror images or the orientation apart).
(b) Cost of one value-and-gradient of 50 Delta0 eigenvalues: ours against the dense baseline
    (jnp.linalg.eigh of M^-1/2 K M^-1/2, diagonal mass, differentiated by JAX) and against our
    forward solve alone, at about 500, 1k, 2k, 5k vertices (dense too) and 20k (ours only).

    python experiments/isospectral.py [--data ../shared/meshes] [--out experiments/results]
        [--no-big] [--iters 150]
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # a script, not a library: float64 throughout

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

import jghks  # noqa: E402
from jghks.mesh import shapes  # noqa: E402


# ---------------------------------------------------------------------- geometry helpers
def align_distance(X, Y):
    """Symmetric mean nearest-neighbour distance between point sets X and Y after centring
    and aligning principal axes (best of the 48 axis permutations and signs)."""
    X, Y = X - X.mean(0), Y - Y.mean(0)
    ux = np.linalg.svd(X, full_matrices=False)[2]
    uy = np.linalg.svd(Y, full_matrices=False)[2]
    Xa, Yb = X @ ux.T, Y @ uy.T
    ty = cKDTree(Yb)
    best = np.inf
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            Z = Xa[:, perm] * np.array(signs)
            d = ty.query(Z)[0].mean() + cKDTree(Z).query(Yb)[0].mean()
            best = min(best, d / 2)
    return best


def area(v, faces):
    p = v[faces]
    return 0.5 * jnp.sum(jnp.linalg.norm(jnp.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1))


def fit(source, target, faces, k0, k1=0, bc1="absolute", iters=150, lr=2e-3, smooth=1.0,
        k1_report=24):
    """Adam on sum_i ((lam_i - lam*_i) / lam*_i)^2 (Delta0, and Delta1 when k1 > 0, zero modes
    skipped) + smooth * |L u|^2 / n, u the displacement, L the source's graph Laplacian."""
    F = faces
    l0t = np.asarray(jghks.diff.spectrum0(target, F, k0)[0])
    l1t = np.asarray(jghks.diff.spectrum1(target, F, k1, bc=bc1)[0]) if k1 else None
    mesh = jghks.Mesh.from_arrays(source, F)
    D = jghks.d0(mesh)
    L = jnp.asarray((D.T @ D).toarray())
    target_area = float(area(jnp.asarray(target), F))
    nz0 = l0t > 1e-8 * l0t.max()
    nz1 = None if l1t is None else l1t > 1e-8 * l1t.max()

    def misfit(v):
        lam0 = jghks.diff.spectrum0(v, F, k0)[0]
        e0 = jnp.where(nz0, (lam0 - l0t) / jnp.where(nz0, l0t, 1.0), 0.0)
        out = jnp.sum(e0 ** 2)
        if k1:
            lam1 = jghks.diff.spectrum1(v, F, k1, bc=bc1)[0]
            e1 = jnp.where(nz1, (lam1 - l1t) / jnp.where(nz1, l1t, 1.0), 0.0)
            out = out + jnp.sum(e1 ** 2)
        return out

    def loss(v):
        u = v - source
        return misfit(v) + smooth * jnp.sum((L @ u) ** 2) / len(v)

    step = jax.jit(jax.value_and_grad(loss))
    errs = jax.jit(lambda v: (jghks.diff.spectrum0(v, F, k0)[0],
                              jghks.diff.spectrum1(v, F, k1_report, bc=bc1)[0]))
    l1_ref = np.asarray(jghks.diff.spectrum1(target, F, k1_report, bc=bc1)[0])
    v = jnp.asarray(source)
    m, s = jnp.zeros_like(v), jnp.zeros_like(v)
    b1, b2 = 0.9, 0.999
    history = []
    for it in range(iters + 1):
        val, g = step(v)
        if it % 10 == 0 or it == iters:
            lam0, lam1 = errs(v)
            history.append(dict(
                it=it, loss=float(val),
                eval0_err=float(np.max(np.abs(np.asarray(lam0)[nz0] - l0t[nz0]) / l0t[nz0])),
                eval1_err=float(np.max(np.abs(np.asarray(lam1) - l1_ref)
                                       / np.maximum(l1_ref, 1e-12 * l1_ref.max()))),
                dist=align_distance(np.asarray(v), target)))
        if it == iters:
            break
        m = b1 * m + (1 - b1) * g
        s = b2 * s + (1 - b2) * g * g
        v = v - lr * (m / (1 - b1 ** (it + 1))) / (jnp.sqrt(s / (1 - b2 ** (it + 1))) + 1e-12)
        v = v - v.mean(0) + jnp.asarray(source).mean(0)  # centroid fixed
        v = v * jnp.sqrt(target_area / area(v, F))  # area fixed (to the target's)
    return np.asarray(v), history


def shape_experiments(out: Path, iters: int, log=print):
    sphere = shapes.icosphere(2)
    F = sphere.faces
    src = np.asarray(sphere.verts)
    ell = src * np.array([1.4, 1.0, 0.7])
    runs = {}
    v, h = fit(src, ell, F, k0=30, iters=iters, lr=3e-3)
    runs["sphere->ellipsoid, Delta0 (30)"] = (v, h, ell, F)
    sq = shapes.square(14)
    Fq = sq.faces
    p = np.asarray(sq.verts) - [0.5, 0.5, 0]
    bumped = p.copy()
    bumped[:, 2] = 0.35 * np.exp(-((p[:, 0] - 0.15) ** 2 + (p[:, 1] + 0.1) ** 2) / 0.05)
    flat = p + 0.002 * np.random.default_rng(0).standard_normal(p.shape) * [0, 0, 1]
    for name, k1 in (("square->bump, Delta0 (24)", 0), ("square->bump, Delta0 (24) + Delta1 (24)", 24)):
        v, h = fit(flat, bumped, Fq, k0=24, k1=k1, iters=iters, lr=3e-3, smooth=0.1)
        runs[name] = (v, h, bumped, Fq)
    for name, (v, h, tgt, _) in runs.items():
        log(f"{name}: eval0 err {h[0]['eval0_err']:.3g} -> {h[-1]['eval0_err']:.3g}, eval1 err "
            f"{h[0]['eval1_err']:.3g} -> {h[-1]['eval1_err']:.3g}, distance {h[0]['dist']:.4f} "
            f"-> {h[-1]['dist']:.4f}")
    figures(runs, out)
    (out / "isospectral_history.json").write_text(json.dumps(
        {name: h for name, (_, h, _, _) in runs.items()}, indent=1))
    return runs


def figures(runs, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for name, (_, h, _, _) in runs.items():
        it = [r["it"] for r in h]
        axes[0].semilogy(it, [r["eval0_err"] for r in h], label=name)
        axes[1].semilogy(it, [r["eval1_err"] for r in h], label=name)
        axes[2].plot(it, [r["dist"] for r in h], label=name)
    axes[0].set_title("max relative error, Delta0 eigenvalues")
    axes[1].set_title("max relative error, Delta1 eigenvalues")
    axes[2].set_title("distance to target (aligned, mean NN)")
    for a in axes:
        a.set_xlabel("iteration")
    axes[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "isospectral_curves.png", dpi=110)
    plt.close(fig)
    fig = plt.figure(figsize=(12, 7))
    for i, (name, (v, h, tgt, F)) in enumerate(runs.items()):
        for j, (X, what) in enumerate(((tgt, "target"), (v, "result"))):
            ax = fig.add_subplot(2, 3, 1 + i + 3 * j, projection="3d")
            ax.plot_trisurf(X[:, 0], X[:, 1], X[:, 2], triangles=F, cmap="viridis",
                            linewidth=0.1, edgecolor="k", alpha=0.9)
            ax.set_title(f"{what}: {name}", fontsize=7)
            lim = np.abs(X).max()
            ax.set_xlim(-lim, lim), ax.set_ylim(-lim, lim), ax.set_zlim(-lim, lim)
    fig.tight_layout()
    fig.savefig(out / "isospectral_shapes.png", dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------- cost
def dense_loss(F, k, w):
    topo = jghks.diff.Topology.of(F)

    def loss(v):
        K, M, kp, mp = jghks.diff.laplacian0(v, topo)
        n = kp.n
        Kd = jnp.zeros((n, n), K.dtype).at[kp.rows, kp.indices].add(K)
        s = 1.0 / jnp.sqrt(M)  # diagonal mass (mixed), its pattern is the diagonal
        lam = jnp.linalg.eigh(Kd * s[:, None] * s[None, :])[0][:k]
        return jnp.dot(lam, w)

    return loss


def median_time(f, v, repeats):
    jax.block_until_ready(f(v))  # compile and warm
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(f(v))
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def cost(out: Path, big: bool, log=print, k=50):
    sizes = [(25, 20), (40, 25), (50, 40), (100, 50)] + ([(200, 100)] if big else [])
    w = jnp.asarray(np.random.default_rng(0).uniform(0.5, 1.5, k))
    rows = []
    for nmaj, nmin in sizes:
        mesh = shapes.torus(nmaj, nmin)
        F = mesh.faces
        v = jnp.asarray(mesh.verts + 0.003 * np.random.default_rng(1).standard_normal(
            mesh.verts.shape))
        n = len(v)
        ours = jax.jit(jax.value_and_grad(lambda x: jnp.dot(jghks.diff.spectrum0(x, F, k)[0], w)))
        fwd = jax.jit(lambda x: jghks.diff.spectrum0(x, F, k)[0])
        rep = 3 if n <= 5000 else 2
        row = dict(n_verts=n, ours_s=median_time(ours, v, rep), forward_s=median_time(fwd, v, rep))
        if n <= 5000:
            dense = jax.jit(jax.value_and_grad(dense_loss(F, k, w)))
            row["dense_s"] = median_time(dense, v, 3 if n <= 2000 else 1)
            g1, g2 = ours(v)[1], dense(v)[1]
            row["grad_rel_diff"] = float(jnp.linalg.norm(g1 - g2) / jnp.linalg.norm(g2))
        rows.append(row)
        log(json.dumps(row))
    lines = ["| vertices | ours: value+grad (s) | forward solve alone (s) | ours / forward | "
             "dense eigh value+grad (s) | dense / ours | rel. grad difference |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        d = r.get("dense_s")
        lines.append(f"| {r['n_verts']} | {r['ours_s']:.3f} | {r['forward_s']:.3f} | "
                     f"{r['ours_s'] / r['forward_s']:.2f} | "
                     + (f"{d:.3f} | {d / r['ours_s']:.1f} | {r['grad_rel_diff']:.1e} |" if d
                        else "- | - | - |"))
    table = "\n".join(lines)
    log(table)
    (out / "isospectral_cost.md").write_text(
        f"# Value and gradient of {k} Delta0 eigenvalues (float64, medians; 3 repeats, "
        "2 at 20k, dense 1 at 5k)\n\n" + table + "\n")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="../shared/meshes")
    ap.add_argument("--out", default="experiments/results")
    ap.add_argument("--iters", type=int, default=150)
    ap.add_argument("--no-big", action="store_true", help="skip the 20k-vertex cost run")
    ap.add_argument("--only", choices=("shape", "cost"), default=None)
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t = time.time()
    if a.only in (None, "shape"):
        shape_experiments(out, a.iters)
    if a.only in (None, "cost"):
        cost(out, not a.no_big)
    print(f"total {time.time() - t:.0f} s")


if __name__ == "__main__":
    main()
