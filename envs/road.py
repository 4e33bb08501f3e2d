"""The two-lane road every scenario runs on: the ego's lane and, to its left, the oncoming one."""

from __future__ import annotations

from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import RoadNetwork

from envs.scenario import EGO_LANE_Y, ONCOMING_LANE_Y


def two_lane_road(length: float, speed_limit: float) -> RoadNetwork:
    """Lanes a -> b (the oncoming lane's y, then the ego's) and b -> a (oncoming traffic),
    ``length`` [m] long; only the outer edges are continuous, the centre line is striped."""
    net = RoadNetwork()
    c, s, n = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
    lanes = [
        ("a", "b", [0, ONCOMING_LANE_Y], [length, ONCOMING_LANE_Y], (c, s)),
        ("a", "b", [0, EGO_LANE_Y], [length, EGO_LANE_Y], (n, c)),
        ("b", "a", [length, ONCOMING_LANE_Y], [0, ONCOMING_LANE_Y], (n, n)),
    ]
    for start, end, origin, stop, lines in lanes:
        net.add_lane(
            start, end, StraightLane(origin, stop, line_types=lines, speed_limit=speed_limit)
        )
    return net
