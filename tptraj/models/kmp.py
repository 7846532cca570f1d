"""KMP / local KMP (Huang et al. 2019; thesis §2.1.4).

Per task and frame: the TP-GMM of `tptraj.models.tpgmm` (joint EM over frames) gives by GMR a
reference trajectory {s_n, μ_n, Σ_n} at `n_ref` time points; KMP predicts mean and covariance at
every step with a squared-exponential kernel k(s, s') = exp(−(s − s')² / (2 w²)):

    μ(s*) = k* (K + λ Σ)⁻¹ μ,      Σ(s*) = N/λ_c · (k(s*, s*) I − k* (K + λ_c Σ)⁻¹ k*ᵀ),

with K = [k(s_i, s_j) I_D], Σ = blockdiag(Σ_n), k* = [k(s*, s_n) I_D], N = n_ref (both solved by
Cholesky; no explicit inverse). The local predictions are mapped to the scene's frames and
fused by a product of Gaussians (`FrameGaussianModel`). Via-points enter as extra reference
points with small covariance (`kmp_predict`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg import block_diag, cho_factor, cho_solve

from schemas.params.baselines import KMPConfig
from tptraj.geometry import FloatArray
from tptraj.models.frames import FrameGaussianModel
from tptraj.models.gaussian import gmr
from tptraj.models.protocol import register
from tptraj.models.tpgmm import em_subsample, fit_tp_gmm, frame_data


def se_kernel(a: FloatArray, b: FloatArray, width: float) -> FloatArray:
    """k(a_i, b_j) = exp(−(a_i − b_j)² / (2 w²)); a (M,), b (N,) -> (M, N)."""
    return np.exp(-0.5 * ((a[:, None] - b[None, :]) / width) ** 2)


def kmp_predict(
    s_ref: FloatArray,
    mean_ref: FloatArray,
    cov_ref: FloatArray,
    s_query: FloatArray,
    lam: float,
    lam_c: float,
    width: float,
) -> tuple[FloatArray, FloatArray]:
    """KMP mean (M, D) and covariance (M, D, D) at s_query (M,) from a reference trajectory
    s_ref (N,), mean_ref (N, D), cov_ref (N, D, D)."""
    n, dim = mean_ref.shape
    eye = np.eye(dim)
    k_ref = np.kron(se_kernel(s_ref, s_ref, width), eye)  # (N·D, N·D)
    k_query = np.kron(se_kernel(s_query, s_ref, width), eye)  # (M·D, N·D)
    sigma = block_diag(*cov_ref)
    alpha = cho_solve(cho_factor(k_ref + lam * sigma), mean_ref.reshape(-1))
    mean = (k_query @ alpha).reshape(len(s_query), dim)
    solved = cho_solve(cho_factor(k_ref + lam_c * sigma), k_query.T)  # (N·D, M·D)
    kq = k_query.reshape(len(s_query), dim, n * dim)
    sq = solved.T.reshape(len(s_query), dim, n * dim)
    cov = (n / lam_c) * (eye[None] - np.einsum("mdk,mek->mde", kq, sq))  # k(s*, s*) = 1
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    return mean, cov


@register
class KMPModel(FrameGaussianModel):
    name = "kmp"
    config_class = KMPConfig

    def _fit_local(
        self, local: FloatArray, s: FloatArray, rng: np.random.Generator
    ) -> tuple[FloatArray, FloatArray, dict[str, Any]]:
        cfg = self.config
        assert isinstance(cfg, KMPConfig)
        sub, s_sub = em_subsample(local, s, cfg.em_steps)
        gmm = fit_tp_gmm(
            frame_data(sub, s_sub), min(cfg.n_components, len(s_sub)), cfg.reg, cfg.n_iter, cfg.tol
        )
        s_ref = np.linspace(0.0, 1.0, min(cfg.n_ref, len(s)))
        dim = local.shape[-1]
        means, covs = [], []
        for f in range(local.shape[1]):
            mu_ref, cov_ref = gmr(gmm.priors, gmm.means[f], gmm.covs[f], s_ref)
            mean, cov = kmp_predict(s_ref, mu_ref, cov_ref, s, cfg.lam, cfg.lam_c, cfg.width)
            means.append(mean)
            covs.append(cov + cfg.jitter * np.eye(dim))
        return np.stack(means), np.stack(covs), {"em_iterations": len(gmm.objective)}
