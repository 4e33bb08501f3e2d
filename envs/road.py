"""The two-lane road every scenario runs on: the ego's lane and, to its left, the oncoming one."""

from __future__ import annotations

import math

import numpy as np
from highway_env.road.lane import AbstractLane, LineType, StraightLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork
from highway_env.vehicle.objects import RoadObject

from envs.scenario import EGO_LANE_Y, ONCOMING_LANE_Y


def two_lane_road(length: float, speed_limit: float) -> RoadNetwork:
    """Lanes a -> b (the oncoming lane's y, then the ego's) and b -> a (oncoming traffic),
    ``length`` [m] long; only the outer edges are continuous, the centre line is striped."""
    net = AxisLaneNetwork()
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


# a lane's (index, start x, start y, direction x, direction y, length, heading)
AxisLane = tuple[LaneIndex, float, float, float, float, float, float]


class AxisLaneNetwork(RoadNetwork):
    """highway-env's ``RoadNetwork`` with the same closest lane at a fraction of its cost.

    Every vehicle of highway-env looks up its closest lane after each of its steps (the ego's
    lookup was 17 % of a plan's env time, under cProfile), through numpy on 2-vectors. For
    straight lanes along an axis, the lookup here does the same float operations on plain
    numbers: the direction's components are -1, 0 or 1, so each dot product is exact in any
    order of summation, and the distances, hence the chosen lane, are highway-env's to the last
    bit. A network with any other lane, and a lookup without a heading, go to highway-env's.
    """

    def __init__(self) -> None:
        super().__init__()
        self._axis_lanes: list[AxisLane] | None = []

    def add_lane(self, _from: str, _to: str, lane: AbstractLane) -> None:
        super().add_lane(_from, _to, lane)
        # in the graph's order, which is np.argmin's order of ties in highway-env's lookup
        indexed = [
            ((_f, _t, i), each)
            for _f, to_dict in self.graph.items()
            for _t, lanes in to_dict.items()
            for i, each in enumerate(lanes)
        ]
        if not all(_along_axis(each) for _, each in indexed):
            self._axis_lanes = None
            return
        self._axis_lanes = [
            (
                index,
                *map(float, each.start),
                *map(float, each.direction),
                float(each.length),
                float(each.heading),
            )
            for index, each in indexed
        ]

    def get_closest_lane_index(
        self, position: np.ndarray, heading: float | None = None
    ) -> LaneIndex:
        if self._axis_lanes is None or heading is None:
            return super().get_closest_lane_index(position, heading)
        x, y, heading = float(position[0]), float(position[1]), float(heading)
        best, best_distance = None, math.inf
        for index, sx, sy, dx, dy, length, lane_heading in self._axis_lanes:
            # StraightLane.local_coordinates, then AbstractLane.distance_with_heading (weight 1)
            ex, ey = x - sx, y - sy
            s = ex * dx + ey * dy
            r = ex * -dy + ey * dx
            angle = abs(((heading - lane_heading + math.pi) % (2 * math.pi)) - math.pi)
            distance = abs(r) + max(s - length, 0) + max(0 - s, 0) + angle
            if distance < best_distance:  # the first of equals, as np.argmin
                best, best_distance = index, distance
        if best is None:  # a non-finite pose (every distance NaN or infinite): np.argmin's answer
            return super().get_closest_lane_index(position, heading)
        return best


def _along_axis(lane: AbstractLane) -> bool:
    """A straight lane whose direction is (+-1, 0) or (0, +-1)."""
    if type(lane) is not StraightLane:
        return False
    dx, dy = (abs(float(v)) for v in lane.direction)
    return {dx, dy} == {0.0, 1.0}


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
