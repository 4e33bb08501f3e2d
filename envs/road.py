"""The two-lane road every scenario runs on: the ego's lane and, to its left, the oncoming one."""

from __future__ import annotations

import math

from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.objects import RoadObject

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


class CheckedPairsRoad(Road):
    """highway-env's ``Road`` with the same collision outcomes at a fraction of its cost.

    highway-env calls ``handle_collisions`` for every pair of vehicles, then tests each pair's
    bounding circles with numpy. Here a pair in which neither vehicle checks collisions is
    skipped (``handle_collisions`` returns at once for it: envs.traffic's vehicles never check,
    so only pairs with the ego remain), and so is a pair whose centres are farther apart than
    highway-env's bounding-circle test allows, by a margin that keeps rounding out of the
    decision; every other pair goes through ``handle_collisions`` in highway-env's order.
    """

    def step(self, dt: float) -> None:
        for vehicle in self.vehicles:
            vehicle.step(dt)
        for i, vehicle in enumerate(self.vehicles):
            for other in self.vehicles[i + 1 :]:
                if (vehicle.check_collisions or other.check_collisions) and not _apart(
                    vehicle, other, dt
                ):
                    vehicle.handle_collisions(other, dt)
            for other in self.objects:
                vehicle.handle_collisions(other, dt)


def _apart(vehicle: RoadObject, other: RoadObject, dt: float) -> bool:
    """Whether highway-env's bounding-circle test (``RoadObject._is_colliding``) certainly
    rules the pair out: centre distance above the sum of half diagonals plus the first's travel
    in dt, with 1 mm to spare."""
    dx = float(other.position[0]) - float(vehicle.position[0])
    dy = float(other.position[1]) - float(vehicle.position[1])
    reach = (vehicle.diagonal + other.diagonal) / 2 + vehicle.speed * dt + 1e-3
    return math.hypot(dx, dy) > reach
