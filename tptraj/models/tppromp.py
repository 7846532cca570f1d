"""TP-ProMP (Yao, Chen, Tripp; thesis §2.1.5).

Per task and frame (object, paired-object and world frames by default): each local demo
ξ_n (T, D) = Ψ w_n + ε, Ψ = I_D ⊗ Φ with Φ (T, B) = [RBFs on normalised time | 1, s, …],
w_n ~ N(μ_w, Σ_w), ε ~ N(0, σ² I). μ_w, Σ_w, σ² are fitted by MAP-EM with an inverse-Wishart
prior IW(Ψ_0 = prior_scale·I, ν) on Σ_w. We take ν = prior_dof − p − 1 (p = D·B, possibly an
improper prior; the posterior mode exists), so the M-step is Σ_w = (Ψ_0 + S)/(N + prior_dof):
a shrinkage that keeps Σ_w SPD with fewer demos than weights without scaling it down p-fold as
a proper prior with ν > p − 1 would. The per-step local Gaussians N(Ψ_t μ_w, Ψ_t Σ_w Ψ_tᵀ + σ² I)
are mapped into the scene's frames and fused by a product of Gaussians (`FrameGaussianModel`).

The issue's optional mixture over weights for multimodal tasks is not implemented (one
Gaussian per task and frame). In the synthetic lab the `shoot` mode (left/centre/right) is
drawn independently of the scene, so no scene-conditioned choice of a mixture component could
lower the ADE; the single Gaussian predicts the mean over modes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from schemas.params.baselines import TPProMPConfig
from tptraj.geometry import FloatArray
from tptraj.models.frames import FrameGaussianModel
from tptraj.models.protocol import register


def basis(s: FloatArray, n_rbf: int, rbf_width: float, poly_degree: int) -> FloatArray:
    """Φ (T, B): n_rbf Gaussian RBFs with centres evenly on [0, 1] and σ = rbf_width × spacing,
    then the monomials s⁰ … s^poly_degree. s: (T,)."""
    centres = np.linspace(0.0, 1.0, n_rbf)
    spacing = 1.0 / max(n_rbf - 1, 1)
    rbf = np.exp(-0.5 * ((s[:, None] - centres[None, :]) / (rbf_width * spacing)) ** 2)
    poly = s[:, None] ** np.arange(poly_degree + 1)[None, :]
    return np.concatenate([rbf, poly], axis=1)


@dataclass(frozen=True)
class ProMP:
    mean_w: FloatArray  # (D·B,), weights grouped per output dimension
    cov_w: FloatArray  # (D·B, D·B)
    noise: float  # σ²


def _spd_inverse(a: FloatArray) -> FloatArray:
    return cho_solve(cho_factor(a), np.eye(a.shape[0]))


def fit_promp(
    demos: FloatArray,
    phi: FloatArray,
    prior_scale: float,
    prior_dof: float,
    n_iter: int,
    noise_floor: float,
) -> ProMP:
    """MAP-EM for a ProMP. demos (N, T, D), phi (T, B)."""
    n, steps, dim = demos.shape
    n_basis = phi.shape[1]
    p = dim * n_basis
    y = np.swapaxes(demos, 1, 2).reshape(n, dim * steps)  # per dimension, then per step
    design = np.kron(np.eye(dim), phi)  # (D·T, D·B)
    gram = design.T @ design
    psi0 = prior_scale * np.eye(p)
    w_ls = np.linalg.solve(gram + 1e-8 * np.eye(p), design.T @ y.T).T  # (N, p)
    mean_w = w_ls.mean(axis=0)
    centred = w_ls - mean_w
    cov_w = (psi0 + centred.T @ centred) / (n + prior_dof)
    noise = max(float(np.mean((y - w_ls @ design.T) ** 2)), noise_floor)
    for _ in range(n_iter):
        prec_w = _spd_inverse(cov_w)
        post_cov = _spd_inverse(prec_w + gram / noise)  # (p, p), the same for every demo
        post_mean = (post_cov @ (prec_w @ mean_w[:, None] + design.T @ y.T / noise)).T  # (N, p)
        mean_w = post_mean.mean(axis=0)
        centred = post_mean - mean_w
        cov_w = (psi0 + centred.T @ centred + n * post_cov) / (n + prior_dof)
        resid = y - post_mean @ design.T
        noise = max(
            float((np.sum(resid**2) + n * np.trace(gram @ post_cov)) / (n * dim * steps)),
            noise_floor,
        )
    return ProMP(mean_w, cov_w, noise)


def promp_steps(model: ProMP, phi: FloatArray, dim: int) -> tuple[FloatArray, FloatArray]:
    """Per-step mean (T, D) and covariance (T, D, D) of a ProMP's trajectory distribution."""
    n_basis = phi.shape[1]
    w = model.mean_w.reshape(dim, n_basis)
    mean = phi @ w.T  # (T, D)
    blocks = model.cov_w.reshape(dim, n_basis, dim, n_basis)
    cov = np.einsum("tb,dbec,tc->tde", phi, blocks, phi) + model.noise * np.eye(dim)
    return mean, cov


@register
class TPProMPModel(FrameGaussianModel):
    name = "tppromp"
    config_class = TPProMPConfig

    def _fit_local(
        self, local: FloatArray, s: FloatArray, rng: np.random.Generator
    ) -> tuple[FloatArray, FloatArray, dict[str, Any]]:
        cfg = self.config
        assert isinstance(cfg, TPProMPConfig)
        phi = basis(s, cfg.n_rbf, cfg.rbf_width, cfg.poly_degree)
        dim = local.shape[-1]
        means, covs, noise = [], [], []
        for f in range(local.shape[1]):
            model = fit_promp(
                local[:, f], phi, cfg.prior_scale, cfg.prior_dof, cfg.n_iter, cfg.noise_floor
            )
            mean, cov = promp_steps(model, phi, dim)
            means.append(mean)
            covs.append(cov)
            noise.append(model.noise)
        return np.stack(means), np.stack(covs), {"noise": noise}
