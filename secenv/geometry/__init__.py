"""Batched planar geometry: convex polygons, reachability regions, Householder frames."""

from secenv.geometry.ellipse import (
    WindowEllipse,
    disk_distance_sum,
    ellipse_contains,
    min_disk_distance_sum,
    reach_boundary,
)
from secenv.geometry.householder import (
    canonical_frame,
    canonical_frame_differential,
    householder,
    householder_differential,
    householder_differential_prop2,
)
from secenv.geometry.polygon import (
    ConvexPolygon,
    check_convex_polygon,
    closest_point,
    contains,
    depth,
    halfspaces,
    segment_hits,
    signed_distance,
)
from secenv.geometry.vectors import norm2

__all__ = [
    "ConvexPolygon",
    "WindowEllipse",
    "canonical_frame",
    "canonical_frame_differential",
    "check_convex_polygon",
    "closest_point",
    "contains",
    "depth",
    "disk_distance_sum",
    "ellipse_contains",
    "halfspaces",
    "householder",
    "householder_differential",
    "householder_differential_prop2",
    "min_disk_distance_sum",
    "norm2",
    "reach_boundary",
    "segment_hits",
    "signed_distance",
]
