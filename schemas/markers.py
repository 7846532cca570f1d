"""`data/markers.parquet`: triangulated DLC keypoints (the `triangulate` stage's output).

Only accepted points are rows: a keypoint that was missing, below the likelihood cut-off or
failed a geometric check is counted in reports/triangulate.json, never written as a point.
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from schemas.contract import ArtifactRow


class MarkerRow(ArtifactRow):
    """One keypoint of one frame, in the physical left-camera frame (mm, OpenCV axes)."""

    primary_key: ClassVar[tuple[str, ...]] = ("demo_id", "frame", "individual", "bodypart")

    demo_id: str = Field(min_length=1)
    frame: int = Field(ge=0)
    individual: str = Field(min_length=1)
    bodypart: str = Field(min_length=1)
    x: float
    y: float
    z: float = Field(gt=0)
    # worst reprojection residual of the two views (px)
    reproj_px: float = Field(ge=0)
    # symmetric epipolar distance of the chosen left/right candidate pair (px)
    epipolar_px: float = Field(ge=0)
    # the smaller likelihood of the chosen pair
    likelihood: float = Field(ge=0, le=1)
