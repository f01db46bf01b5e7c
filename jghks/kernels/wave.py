"""Wave kernel signatures (Aubry, Schlickewei & Cremers 2011): the classic WKS from Delta0, and
the 1-form wave kernel signature (GWKS) from Delta1, in the same per-face tensor form as the GHKS.

Derivation. The heat kernel weighs eigenpair i by exp(-lam_i t), a low-pass filter in lam whose
width grows with 1/t: every time scale is dominated by the lowest eigenpairs, so the HKS is
blurry at small scales. Aubry et al. model a quantum particle of energy distribution f_e on the
surface; the average probability of finding it at x is sum_i f_e(lam_i)^2 phi_i(x)^2, and with
log-normal energies, f_e(lam)^2 = exp(-(e - log lam)^2 / (2 sigma^2)), each "energy" e selects a
band of eigenpairs around lam = exp(e): a band-pass filter in log lam. Normalizing by
sum_i f_e(lam_i)^2 makes every band count alike:

    WKS(x, e)  = sum_i W(e, i) phi_i(x)^2        / sum_i W(e, i),
    K1w(e)_f   = sum_i W(e, i) v_i(f) v_i(f)^T   / sum_i W(e, i),   W(e, i) = f_e(lam_i)^2,

the second with the Delta1 eigenforms' Whitney vectors v_i(f) at the face barycenters
(docs/method.md §5), a symmetric 2x2 tensor per face like the GHKS's K1(t), with the same four
invariants (smaller and larger eigenvalue, trace, determinant). Zero eigenvalues (constants of
Delta0, harmonic 1-forms of Delta1) have no log and get weight 0.

Energies and sigma as pyFM's ``auto_WKS`` (so the WKS equals pyFM's): with lam_min the smallest
and lam_max the largest non-zero eigenvalue, e_min = log lam_min, e_max = log lam_max,
sigma = 7 (e_max - e_min) / n, and n energies evenly spaced in [e_min + 2 sigma, e_max - 2 sigma].
Units: the WKS is in L^-2 (like phi^2), K1w in L^-2 (like v v^T); both are unchanged by scaling
the spectrum by a constant factor except for that unit, since log lam shifts by a constant and
the energies shift with it.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import signatures as sig


@partial(jax.jit, static_argnames=("n",))
def wks_energies(evals: Float[Array, " k"], n: int = 100, rtol: float = 1e-8
                 ) -> tuple[Float[Array, " n"], Float[Array, ""]]:
    """(n,) energies (log lam) and sigma by pyFM's ``auto_WKS`` rule on the non-zero
    eigenvalues (those above ``rtol`` times the largest)."""
    lam_max = jnp.max(evals)
    nonzero = evals > rtol * lam_max
    e_min = jnp.log(jnp.min(jnp.where(nonzero, evals, lam_max)))
    e_max = jnp.log(lam_max)
    sigma = 7.0 * (e_max - e_min) / n
    return jnp.linspace(e_min + 2 * sigma, e_max - 2 * sigma, n), sigma


@jax.jit
def wave_weights(evals: Float[Array, " k"], energies: Float[Array, " n"], sigma,
                 rtol: float = 1e-8) -> Float[Array, "n k"]:
    """(n, k) W(e, i) = exp(-(e - log lam_i)^2 / (2 sigma^2)) / sum_i (the same), 0 for zero
    eigenvalues: the normalized band-pass weights of the wave kernel."""
    nonzero = evals > rtol * jnp.max(evals)
    logs = jnp.log(jnp.where(nonzero, evals, 1.0))
    W = jnp.exp(-((energies[:, None] - logs[None, :]) ** 2) / (2 * sigma * sigma))
    W = jnp.where(nonzero[None, :], W, 0.0)
    return W / jnp.maximum(W.sum(axis=1, keepdims=True), jnp.finfo(W.dtype).tiny)


@jax.jit
def wks(evals: Float[Array, " k"], evecs: Float[Array, "v k"], energies: Float[Array, " n"],
        sigma) -> Float[Array, "n v"]:
    """(n, v) wave kernel signature of Delta0 eigenpairs: (W @ (phi^2)^T), W normalized."""
    W = wave_weights(evals, energies, sigma).astype(evecs.dtype)
    return W @ (evecs * evecs).T


@partial(jax.jit, static_argnames=("chunk", "by_face"))
def gwks_invariants(evals: Float[Array, " k"], vectors, energies: Float[Array, " n"], sigma,
                    chunk: int | None = sig.DEFAULT_CHUNK, by_face: bool = False
                    ) -> sig.Invariants:
    """The four invariants (n, f) each of the 1-form wave kernel tensor K1w(e) at every face,
    from Delta1 eigenvalues and Whitney vectors (k, f, 2) (or (f, 2, k) with ``by_face``)."""
    return sig.spectral_invariants(wave_weights(evals, energies, sigma), vectors, chunk=chunk,
                                   by_face=by_face)
