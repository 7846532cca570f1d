"""TP-GMM (Calinon 2016; thesis §2.1.2).

Per task: the demos' poses expressed in every frame (objects' initial poses, paired-object
frames and the world frame by default; see `FrameConfig`) with normalised time s as input;
one GMM fitted to all frames jointly (shared responsibilities, `fit_tp_gmm`, on `em_steps`
evenly spaced steps per demo); reproduction by GMR on s in each frame, mapped into the new
scene's frames and fused by a product of Gaussians over frames (positions and orientations
as two products unless `joint_orientation`, see `tptraj.models.frames.fuse_in_world`).

Order (documented choice): **GMR in each frame, then the product** — the per-frame
conditionals p_f(ξ | s) are computed once at fit time (they do not depend on the scene) and
only their affine map + product runs at predict time. The alternative, the product of the
joint (s, ξ) components followed by one GMR, fuses the frames per component and lets the time
covariance of every frame enter the conditioning; it costs a K-fold product per scene and, with
the time column duplicated in every frame, over-counts time. Both agree for one frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from schemas.params.baselines import TPGMMConfig
from tptraj.geometry import FloatArray
from tptraj.models.frames import FrameGaussianModel
from tptraj.models.gaussian import TPGMM, fit_tp_gmm, gmr
from tptraj.models.protocol import register


def frame_data(local: FloatArray, s: FloatArray) -> FloatArray:
    """EM input (F, N·T, 1 + D): [s, ξ] of every step of every demo, per frame.
    local: (N, F, T, D), s: (T,)."""
    n, n_frames, steps, dim = local.shape
    data = np.empty((n_frames, n * steps, 1 + dim))
    data[..., 0] = np.tile(s, n)
    data[..., 1:] = np.moveaxis(local, 1, 0).reshape(n_frames, n * steps, dim)
    return data


def per_frame_gmr(model: TPGMM, s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """GMR on time in each frame: (F, T, D), (F, T, D, D)."""
    outs = [
        gmr(model.priors, model.means[f], model.covs[f], s) for f in range(model.means.shape[0])
    ]
    return np.stack([o[0] for o in outs]), np.stack([o[1] for o in outs])


def em_subsample(local: FloatArray, s: FloatArray, em_steps: int) -> tuple[FloatArray, FloatArray]:
    """At most `em_steps` evenly spaced steps of every demo (always the first and last):
    consecutive steps of aligned demos are nearly redundant for EM, and its cost is linear
    in the sample count. local (N, F, T, D), s (T,)."""
    if len(s) <= em_steps:
        return local, s
    keep = np.unique(np.round(np.linspace(0, len(s) - 1, em_steps)).astype(int))
    return local[:, :, keep], s[keep]


def fit_local_tpgmm(
    local: FloatArray, s: FloatArray, cfg: TPGMMConfig
) -> tuple[FloatArray, FloatArray, TPGMM]:
    """Joint EM on (a subsample of) the local demos, then GMR at every step s."""
    sub, s_sub = em_subsample(local, s, cfg.em_steps)
    n_components = min(cfg.n_components, len(s_sub))
    model = fit_tp_gmm(frame_data(sub, s_sub), n_components, cfg.reg, cfg.n_iter, cfg.tol)
    mean, cov = per_frame_gmr(model, s)
    return mean, cov, model


@register
class TPGMMModel(FrameGaussianModel):
    name = "tpgmm"
    config_class = TPGMMConfig

    def _fit_local(
        self, local: FloatArray, s: FloatArray, rng: np.random.Generator
    ) -> tuple[FloatArray, FloatArray, dict[str, Any]]:
        assert isinstance(self.config, TPGMMConfig)
        mean, cov, model = fit_local_tpgmm(local, s, self.config)
        return (
            mean,
            cov,
            {"em_iterations": len(model.objective), "objective": float(model.objective[-1])},
        )
