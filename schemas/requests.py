"""The scenes a trained model is asked to predict for (`python -m tptraj.predict`).

One row per object of a new arrangement: which scene and task it belongs to, and the object's
initial pose in world coordinates (mm, scalar-last quaternion), as fit_poses writes a recorded
demo's scene. `has_orientation` false says the object's orientation is unknown (its quaternion
columns then hold the identity, as in `schemas.demos`); `tptraj.predict.read_request` fills both
when the table leaves them out. A quaternion typed with a few decimals is not unit to the
artifacts' 1e-6, so the table's rule is looser (`QUAT_TOLERANCE`), and `tptraj.predict`
normalises each one.
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from schemas.demos import ObjectPoseRow

# |‖q‖ − 1| allowed in a request: four decimals per component stay within ~1e-4
QUAT_TOLERANCE = 1e-3


class SceneRequestRow(ObjectPoseRow):
    """One object of one requested scene (`demo_id` names the scene)."""

    quaternions: ClassVar[tuple[tuple[str, str, str, str], ...]] = ()  # checked by the reader

    task: str = Field(min_length=1)
    has_orientation: bool
