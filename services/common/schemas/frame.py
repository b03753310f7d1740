"""The coordinate frame every scene travels in, and the checks that hold a client to it.

Room frame: x and y span the floor, z points up, metres, origin at a corner of the room's floor. An
object is a unit cloud (zero-centred, bounding-box diagonal 1, in the object's own axes, parallel to
the room's) placed at ``centre`` and sized by ``scale`` (its bounding-box diagonal in metres): a room
point is ``centre + scale * p``. Clouds sent in metres, or scales in centimetres, are refused here
with a 422 rather than silently giving nonsense (or a non-finite value in FP32).
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import AfterValidator, Field

from services.common.codec import Array

FRAME_DESCRIPTION = (
    "Room frame: x, y on the floor, z up, metres, origin at a floor corner. Each object is a unit cloud "
    "(zero-centred, bounding-box diagonal 1) placed at its centre and sized by its scale: a point of the "
    "room is centre + scale * p."
)
CLOUD_CENTRE_TOLERANCE = 0.1
"""Largest distance of a cloud's bounding-box centre from the origin."""
CLOUD_DIAGONAL_RANGE = (0.5, 2.0)
"""Bounding-box diagonals accepted as 'unit-sized' (the env's are 1; a unit-radius sphere is 1.7)."""
MAX_ROOM_EXTENT_M = 100.0
"""Largest |coordinate| of an object centre: a room is metres, not light years."""
MAX_SCALE_M = 50.0
"""Largest object scale, metres."""


def check_unit_clouds(points: np.ndarray) -> np.ndarray:
    """``points`` [N, P, 3] if every cloud is zero-centred and unit-sized within the tolerances, else
    ValueError saying which cloud is not and how. Other shapes pass: the route checks shapes."""
    if points.ndim != 3 or points.shape[-1] != 3 or points.shape[0] == 0 or points.shape[1] == 0:
        return points
    if points.dtype.kind != "f":
        return points
    # reduced along contiguous rows: numpy's min over the middle axis of [N, P, 3] is 20x slower
    # (7 ms of a 70-object request, on the client and again on the server)
    rows = np.ascontiguousarray(points.transpose(0, 2, 1))
    low, high = rows.min(axis=2).astype(np.float64), rows.max(axis=2).astype(np.float64)
    diagonal = np.linalg.norm(high - low, axis=1)
    offset = np.linalg.norm((high + low) / 2, axis=1)
    off_centre = np.flatnonzero(offset > CLOUD_CENTRE_TOLERANCE)
    if off_centre.size:
        i = int(off_centre[0])
        raise ValueError(
            f"cloud {i} is not zero-centred: its bounding-box centre is {offset[i]:.3g} from the origin "
            f"(at most {CLOUD_CENTRE_TOLERANCE}); send clouds in the object frame, placement in centres"
        )
    low_d, high_d = CLOUD_DIAGONAL_RANGE
    wrong_size = np.flatnonzero((diagonal < low_d) | (diagonal > high_d))
    if wrong_size.size:
        i = int(wrong_size[0])
        raise ValueError(
            f"cloud {i} is not unit-sized: its bounding-box diagonal is {diagonal[i]:.3g} (must be in "
            f"[{low_d}, {high_d}]); divide the cloud by its diagonal and send that as the scale, in metres"
        )
    return points


def _in_room(centres: np.ndarray) -> np.ndarray:
    if centres.size and np.abs(centres.astype(np.float64)).max() > MAX_ROOM_EXTENT_M:
        raise ValueError(f"centres are metres in a room: each coordinate must be within +-{MAX_ROOM_EXTENT_M}")
    return centres


def _object_sized(scales: np.ndarray) -> np.ndarray:
    if scales.size and np.abs(scales.astype(np.float64)).max() > MAX_SCALE_M:
        raise ValueError(f"scales are metres: each must be at most {MAX_SCALE_M}")
    return scales


UnitClouds = Annotated[
    Array,
    AfterValidator(check_unit_clouds),
    Field(
        json_schema_extra={
            "x-frame": f"bounding-box centre within {CLOUD_CENTRE_TOLERANCE} of the origin, diagonal in "
            f"[{CLOUD_DIAGONAL_RANGE[0]}, {CLOUD_DIAGONAL_RANGE[1]}]; " + FRAME_DESCRIPTION
        }
    ),
]
RoomCentres = Annotated[
    Array, AfterValidator(_in_room), Field(json_schema_extra={"x-frame": f"|x| <= {MAX_ROOM_EXTENT_M} m"})
]
ObjectScales = Annotated[
    Array, AfterValidator(_object_sized), Field(json_schema_extra={"x-frame": f"(0, {MAX_SCALE_M}] m"})
]
