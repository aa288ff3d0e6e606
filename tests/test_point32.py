"""Far coordinates through geometry_msgs/Point32 (float32 on the wire): the node takes the
vertices as they arrive, converted to float64 exactly, so an obstacle far from the origin is
where the message puts it, within half the float32 spacing there (docs/node.md, "Far
coordinates")."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import Point32, Polygon
from rclpy.serialization import deserialize_message, serialize_message

from bomp_ros.ros.conversions import polygon_points
from bomp_ros.world.obstacles import to_pieces


@pytest.mark.parametrize("origin_m, spacing_m", [(1.0e4, 2.0**-10), (1.0e6, 2.0**-4)])
def test_a_box_far_out_keeps_its_float32_vertices_and_stays_a_box(origin_m, spacing_m):
    assert np.spacing(np.float32(origin_m)) == spacing_m  # about 1 mm at 10 km, 6.25 cm at 1 000 km
    box = [(origin_m + 0.03, origin_m), (origin_m + 0.53, origin_m), (origin_m + 0.53, origin_m + 0.31),
           (origin_m + 0.03, origin_m + 0.31)]
    sent = Polygon(points=[Point32(x=x, y=y, z=0.0) for x, y in box])
    received = deserialize_message(serialize_message(sent), Polygon)  # the wire's float32 (CDR), as DDS delivers it
    points = polygon_points(received.points)
    assert points == [(float(np.float32(x)), float(np.float32(y))) for x, y in box]  # nothing else changes them
    assert np.max(np.abs(np.array(points) - np.array(box))) <= spacing_m / 2
    pieces, note = to_pieces(points, "obstacle id 1")
    assert len(pieces) == 1 and note == ""
    assert np.max(np.abs(np.sort(pieces[0], axis=0) - np.sort(np.array(points), axis=0))) == 0.0
