"""Road geometry shared by every family (highway-env world frame, metres): envs.scenario."""

LANE_WIDTH = 4.0  # [m]
EGO_LANE_Y = 4.0  # [m] centre of the ego lane
ONCOMING_LANE_Y = 0.0  # [m] centre of the oncoming lane
ROAD_Y_MIN = ONCOMING_LANE_Y - LANE_WIDTH / 2  # [m] left road edge (seen from the ego)
ROAD_Y_MAX = EGO_LANE_Y + LANE_WIDTH / 2  # [m] right road edge
CENTRE_LINE_Y = (EGO_LANE_Y + ONCOMING_LANE_Y) / 2  # [m] ego centre beyond it: in oncoming lane
EGO_START_X = 50.0  # [m]
VEHICLE_LENGTH = 5.0  # [m] highway-env's Vehicle.LENGTH
