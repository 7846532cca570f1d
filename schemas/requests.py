"""The scenes a trained model is asked to predict for (`python -m tptraj.predict`).

One row per object of a new arrangement: which scene and task it belongs to, and the object's
initial pose in world coordinates (mm, scalar-last quaternion), as fit_poses writes a recorded
demo's scene. `has_orientation` false says the object's orientation is unknown (its quaternion
columns then hold the identity, as in `schemas.demos`).
"""

from __future__ import annotations

from pydantic import Field

from schemas.demos import ObjectPoseRow


class SceneRequestRow(ObjectPoseRow):
    """One object of one requested scene (`demo_id` names the scene)."""

    task: str = Field(min_length=1)
    has_orientation: bool
