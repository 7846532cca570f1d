"""Gaussian machinery shared by the task-parameterised models (TP-GMM, KMP, TP-ProMP).

- `fit_tp_gmm`: EM for a GMM observed in F frames at once (Calinon 2016): one set of
  responsibilities shared by all frames, computed in the log domain; k-bins initialisation on
  the time column; covariance regularised on the diagonal.
- `gmr`: Gaussian mixture regression on the input (time) column.
- `gaussian_product`: product of Gaussians (fusion of the per-frame predictions).

All functions are pure and operate on arrays; shapes are in the docstrings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp

FloatArray = NDArray[np.float64]

LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class TPGMM:
    """A GMM with K components observed in F frames (each frame has its own means/covs)."""

    priors: FloatArray  # (K,)
    means: FloatArray  # (F, K, D)
    covs: FloatArray  # (F, K, D, D)
    objective: FloatArray  # (n_iter,) penalised log-likelihood per EM iteration (see fit_tp_gmm)


def kbins_responsibilities(time: FloatArray, n_components: int) -> FloatArray:
    """Hard assignment of samples to K equal-width bins of the time column. time: (N,) -> (N, K)."""
    lo, hi = float(time.min()), float(time.max())
    edges = np.linspace(lo, hi, n_components + 1)
    k = np.clip(np.searchsorted(edges, time, side="right") - 1, 0, n_components - 1)
    resp = np.zeros((len(time), n_components))
    resp[np.arange(len(time)), k] = 1.0
    return resp


def _m_step(
    data: FloatArray, resp: FloatArray, reg: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """MAP M-step. data (F, N, D), resp (N, K) -> priors (K,), means (F, K, D), covs (F, K, D, D).

    Σ = (Σ_n h_nk (x−μ)(x−μ)ᵀ + reg·I) / N_k: the maximiser of the likelihood times the prior
    exp(−reg/2 · tr Σ⁻¹), i.e. diagonal regularisation that keeps EM monotone (in the
    penalised objective) instead of breaking it as an ad-hoc `Σ + reg·I` would.
    """
    n_k = resp.sum(axis=0) + 1e-12  # (K,)
    priors = n_k / n_k.sum()
    means = np.einsum("nk,fnd->fkd", resp, data) / n_k[None, :, None]
    centred = data[:, None, :, :] - means[:, :, None, :]  # (F, K, N, D)
    weighted = centred * resp.T[None, :, :, None]
    covs = np.swapaxes(weighted, -1, -2) @ centred  # (F, K, D, D), as batched BLAS products
    dim = data.shape[2]
    covs = (covs + reg * np.eye(dim)) / n_k[None, :, None, None]
    return priors, means, covs


def _log_joint(
    data: FloatArray, priors: FloatArray, means: FloatArray, covs: FloatArray
) -> FloatArray:
    """log π_k + Σ_f log N(x_fn | μ_fk, Σ_fk). data (F, N, D) -> (N, K).

    Batched over (f, k): whitening by the inverse of each (tiny, triangular) Cholesky factor.
    """
    chol = np.linalg.cholesky(covs)  # (F, K, D, D)
    whiten = np.linalg.inv(chol)
    diff = data[:, None, :, :] - means[:, :, None, :]  # (F, K, N, D)
    z = diff @ np.swapaxes(whiten, -1, -2)
    log_det = 2.0 * np.sum(np.log(np.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)  # (F, K)
    log_p = -0.5 * (np.sum(z * z, axis=-1) + log_det[..., None] + data.shape[2] * LOG_2PI)
    return log_p.sum(axis=0).T + np.log(priors + 1e-300)


def fit_tp_gmm(
    data: FloatArray, n_components: int, reg: float, n_iter: int, tol: float = 1e-6
) -> TPGMM:
    """Joint EM over frames with shared responsibilities.

    data: (F, N, D), the same N samples expressed in F frames; column 0 is the input (time),
    used for the k-bins initialisation. Returns the fitted TPGMM; `objective` records the
    penalised log-likelihood Σ_n log Σ_k π_k Π_f N(x_fn|μ_fk,Σ_fk) − reg/2 Σ_fk tr Σ_fk⁻¹,
    which EM never decreases. Stops when it changes by ≤ tol per sample (Calinon's criterion).
    """
    if data.ndim != 3:
        raise ValueError(f"fit_tp_gmm: data must be (F, N, D), got shape {data.shape}")
    n = data.shape[1]
    if n < n_components:
        raise ValueError(f"fit_tp_gmm: {n} samples for {n_components} components")
    resp = kbins_responsibilities(data[0, :, 0], n_components)
    priors, means, covs = _m_step(data, resp, reg)
    history: list[float] = []
    for _ in range(n_iter):
        log_joint = _log_joint(data, priors, means, covs)
        log_norm = logsumexp(log_joint, axis=1)  # (N,)
        penalty = 0.5 * reg * float(np.trace(precision(covs), axis1=-2, axis2=-1).sum())
        history.append(float(log_norm.sum() - penalty))
        if len(history) > 1 and abs(history[-1] - history[-2]) <= tol * n:
            break
        resp = np.exp(log_joint - log_norm[:, None])
        # subnormal responsibilities make every later product ~10× slower; they carry no mass
        resp[resp < 1e-100] = 0.0
        priors, means, covs = _m_step(data, resp, reg)
    return TPGMM(priors=priors, means=means, covs=covs, objective=np.asarray(history))


def gmr(
    priors: FloatArray, means: FloatArray, covs: FloatArray, query: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Gaussian mixture regression of the outputs on input column 0.

    priors (K,), means (K, D), covs (K, D, D), query (M,) -> mean (M, D−1), cov (M, D−1, D−1)
    (the moment-matched single Gaussian of the conditional mixture).
    """
    mu_in = means[:, 0]  # (K,)
    var_in = covs[:, 0, 0]  # (K,)
    diff = query[:, None] - mu_in[None, :]  # (M, K)
    log_w = np.log(priors + 1e-300) - 0.5 * (diff**2 / var_in + np.log(2 * np.pi * var_in))
    w = np.exp(log_w - logsumexp(log_w, axis=1, keepdims=True))  # (M, K)
    gain = covs[:, 1:, 0] / var_in[:, None]  # (K, D−1)
    cond_mean = means[None, :, 1:] + diff[:, :, None] * gain[None]  # (M, K, D−1)
    cond_cov = covs[:, 1:, 1:] - np.einsum("ki,kj->kij", gain, covs[:, 0, 1:])  # (K, D−1, D−1)
    mean = np.einsum("mk,mkd->md", w, cond_mean)
    spread = cond_mean - mean[:, None, :]
    cov = np.einsum("mk,kde->mde", w, cond_cov) + np.einsum("mk,mkd,mke->mde", w, spread, spread)
    return mean, cov


def precision(cov: FloatArray) -> FloatArray:
    """Σ⁻¹ of SPD matrices (..., D, D), as a batched linear solve against the identity."""
    out = np.linalg.solve(cov, np.broadcast_to(np.eye(cov.shape[-1]), cov.shape))
    return np.asarray(out, dtype=np.float64)


def gaussian_product(means: FloatArray, covs: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Product of F Gaussians along axis 0: means (F, ..., D), covs (F, ..., D, D)
    -> mean (..., D), cov (..., D, D); Σ = (Σ_f Σ_f⁻¹)⁻¹, μ = Σ Σ_f Σ_f⁻¹ μ_f."""
    prec = precision(covs)
    total = prec.sum(axis=0)
    info = np.einsum("f...de,f...e->...d", prec, means)
    mean = np.linalg.solve(total, info[..., None])[..., 0]
    return mean, precision(total)
