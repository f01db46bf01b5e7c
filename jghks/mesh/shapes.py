"""Meshes built in code, with known spectra (docs/method.md §10): for tests and benchmarks."""

from __future__ import annotations

import numpy as np

from .container import Mesh


def square(n: int, size: float = 1.0, jitter: float = 0.0, seed: int = 0) -> Mesh:
    """The square [0, size]^2 as an n x n grid of vertices ((n-1)^2 cells, two triangles each,
    diagonals alternating so the mesh has no preferred direction).

    ``jitter`` moves interior vertices by up to that fraction of the spacing (uniformly, seeded),
    which makes the mesh non-Delaunay for jitter around 0.2 and above.
    """
    if n < 2:
        raise ValueError("square: n must be at least 2")
    x = np.linspace(0.0, size, n)
    X, Y = np.meshgrid(x, x, indexing="xy")
    verts = np.stack([X.ravel(), Y.ravel(), np.zeros(n * n)], axis=1)
    if jitter:
        h = size / (n - 1)
        interior = (X.ravel() > 0) & (X.ravel() < size) & (Y.ravel() > 0) & (Y.ravel() < size)
        rng = np.random.default_rng(seed)
        verts[interior, :2] += rng.uniform(-jitter * h, jitter * h, (interior.sum(), 2))
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="xy")
    i, j = i.ravel(), j.ravel()
    a = j * n + i
    b, c, d = a + 1, a + n + 1, a + n  # counter-clockwise cell corners
    flip = (i + j) % 2 == 1
    t1 = np.where(flip[:, None], np.stack([a, b, d], 1), np.stack([a, b, c], 1))
    t2 = np.where(flip[:, None], np.stack([b, c, d], 1), np.stack([a, c, d], 1))
    return Mesh.from_arrays(verts, np.concatenate([t1, t2]), name=f"square{n}")


def icosphere(subdivisions: int, radius: float = 1.0) -> Mesh:
    """A geodesic sphere: an icosahedron subdivided ``subdivisions`` times, projected to the
    sphere (10 * 4^s + 2 vertices)."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return Mesh.from_arrays(s.vertices, s.faces, name=f"icosphere{subdivisions}")


def torus(n_major: int, n_minor: int, major: float = 1.0, minor: float = 0.4) -> Mesh:
    """A torus of revolution triangulated on an n_major x n_minor grid (genus 1, beta1 = 2)."""
    u = 2 * np.pi * np.arange(n_major) / n_major
    v = 2 * np.pi * np.arange(n_minor) / n_minor
    U, V = np.meshgrid(u, v, indexing="ij")
    verts = np.stack(
        [(major + minor * np.cos(V)) * np.cos(U), (major + minor * np.cos(V)) * np.sin(U),
         minor * np.sin(V)], axis=-1,
    ).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    i, j = i.ravel(), j.ravel()
    idx = lambda a, b: (a % n_major) * n_minor + (b % n_minor)  # noqa: E731
    a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return Mesh.from_arrays(verts, faces, name=f"torus{n_major}x{n_minor}")
