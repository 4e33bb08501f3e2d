"""OvertakingEnv: a two-way road with a slow lead column ahead of the ego and oncoming traffic.

A highway-env ``AbstractEnv`` written as its template asks: ``_reset`` builds the scene from the
episode seed, ``_rewards`` returns the named reward terms (weighted by ``ScenarioConfig.reward``,
exposed in ``info["rewards"]``), ``_is_terminated`` / ``_is_truncated`` end the episode.
Geometry and scenario parameters: ``envs.scenario``; metric definitions: ``envs.metrics``.

Action: highway-env ``ContinuousAction`` [acceleration, steering] in [-1, 1]^2 (mapped to
+-6 m/s^2 and +-pi/4 rad) at the control frequency, 10 Hz, simulated at 10 Hz. ``PlanEnv``
(envs.wrappers) drives it with plans through the tracking controller.
Observation: ``envs.observation`` tokens (11, 9) by default; ``observation={"type": "Kinematics"}``
gives highway-env's stock observation of the same scene (for benchmarks).

Other vehicles follow the scenario's ``traffic`` models (``envs.traffic``): ``scripted`` (every
built-in family) do not react to the ego, so a blind overtake into an oncoming gap that is too
short ends head-on; ``idm`` brake for whatever is ahead in their lane, the ego included.

Info keys added per control step: success, collided, collision_kind (0 none, else 1 + its index
in ``metrics.COLLISION_KINDS``), offroad, timeout, route_completion [%],
driving_score [%], efficiency [%], comfort [%], oncoming_time [s], min_ttc [s], elapsed [s],
in_oncoming_lane, family_id (index in ``FAMILIES``, -1 for a family given by path).
"""

from __future__ import annotations

import numpy as np
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.action import action_factory
from highway_env.envs.common.observation import observation_factory
from highway_env.vehicle.graphics import VehicleGraphics
from highway_env.vehicle.kinematics import Vehicle

from envs.action import CheckedContinuousAction
from envs.metrics import (
    COLLISION_KINDS,
    EpisodeAccumulator,
    classify_collision,
    driving_score,
    time_to_collision,
)
from envs.observation import TokenObservation
from envs.road import CheckedPairsRoad, two_lane_road
from envs.scenario import (
    CENTRE_LINE_Y,
    EGO_LANE_Y,
    EGO_START_X,
    FAMILIES,
    ONCOMING_LANE_Y,
    ROAD_Y_MAX,
    ROAD_Y_MIN,
    VEHICLE_LENGTH,
    ScenarioConfig,
    load_scenario,
)
from envs.traffic import ReactiveVehicle, StopProfile, traffic_vehicle

TOKEN_OBSERVATION = "RLBridgeTokens"
CONTROL_FREQUENCY = 10  # [Hz]
JERK_SCALE = 8.37  # [m/s^3] reward normalisation, the comfort bound
VEHICLE_WIDTH = 2.0  # [m] highway-env's Vehicle.WIDTH


class OvertakingEnv(AbstractEnv):
    """Overtake a slow lead column on a two-way road (one scenario family per instance)."""

    def __init__(
        self,
        scenario: ScenarioConfig | str = "clear",
        config: dict | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.scenario = (
            scenario if isinstance(scenario, ScenarioConfig) else load_scenario(scenario)
        )
        name = self.scenario.name
        self.family_id = FAMILIES.index(name) if name in FAMILIES else -1
        self._others: list[Vehicle] = []
        self._n_leads = 0
        super().__init__(config, render_mode)

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "observation": {"type": TOKEN_OBSERVATION},
                "action": {
                    "type": "ContinuousAction",
                    "acceleration_range": [-6.0, 6.0],  # [m/s^2]
                    "steering_range": [-np.pi / 4, np.pi / 4],  # [rad]
                },
                "simulation_frequency": CONTROL_FREQUENCY,  # [Hz]
                "policy_frequency": CONTROL_FREQUENCY,  # [Hz]
                "screen_width": 800,  # [px]
                "screen_height": 160,  # [px]
                "centering_position": [0.3, 0.5],
                "scaling": 4.0,
            }
        )
        return config

    def define_spaces(self) -> None:
        """As highway-env's, plus the project's token observation type, and its continuous
        action with cheaper checks (envs.action)."""
        obs_config = self.config["observation"]
        if obs_config["type"] == TOKEN_OBSERVATION:
            self.observation_type = TokenObservation(self)
        else:
            self.observation_type = observation_factory(self, obs_config)
        action_config = self.config["action"]
        if action_config["type"] == "ContinuousAction":
            self.action_type = CheckedContinuousAction(self, **action_config)
        else:
            self.action_type = action_factory(self, action_config)
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    @property
    def dt(self) -> float:
        """[s] one control step."""
        return 1.0 / self.config["policy_frequency"]

    @property
    def goal_x(self) -> float:
        """[m] the route ends where the ego centre crosses this x."""
        return EGO_START_X + self.scenario.route_length

    # --- scene ---------------------------------------------------------------------------------

    def _reset(self) -> None:
        self._make_road()
        self._make_vehicles()
        ego = self.vehicle
        self._control_steps = 0
        self._best_x = float(ego.position[0])
        self._prev_speed = float(ego.speed)
        self._prev_heading = float(ego.heading)
        self._prev_accel = 0.0
        self._collided = self._offroad = self._reached = False
        self._collision_kind = 0
        self._in_oncoming = bool(ego.position[1] < CENTRE_LINE_Y)
        self._stats = EpisodeAccumulator(self.scenario.speed_limit)
        self._terms = dict.fromkeys(
            ("progress", "collision", "offroad", "oncoming_lane", "jerk", "completion"), 0.0
        )

    def _make_road(self) -> None:
        net = two_lane_road(self.scenario.road_length, self.scenario.speed_limit)
        self.road = CheckedPairsRoad(
            network=net, np_random=self.np_random, record_history=self.config["show_trajectories"]
        )

    def _make_vehicles(self) -> None:
        """Sample the scene; every random number comes from ``self.np_random`` (the seed)."""
        cfg, rng = self.scenario, self.np_random
        v0 = rng.uniform(*cfg.ego_speed)
        lateral = rng.uniform(-cfg.ego_lateral_offset, cfg.ego_lateral_offset)
        heading = rng.uniform(-cfg.ego_heading_error, cfg.ego_heading_error)
        ego = self.action_type.vehicle_class(
            self.road, np.array([EGO_START_X, EGO_LANE_Y + lateral]), heading, v0
        )
        ego.color = VehicleGraphics.EGO_COLOR  # leads blue, oncoming yellow (red once crashed)
        self.road.vehicles.append(ego)
        self.vehicle = ego

        self._others = []
        lead_speed = rng.uniform(*cfg.lead_speed)
        x = EGO_START_X + rng.uniform(*cfg.lead_gap)
        lead_xs = []
        for i in range(rng.integers(cfg.lead_count[0], cfg.lead_count[1] + 1)):
            if i:
                x += rng.uniform(*cfg.lead_spacing)
            lead_xs.append(x)

        oncoming: list[Vehicle] = []
        count = int(rng.integers(cfg.oncoming_count[0], cfg.oncoming_count[1] + 1))
        # Nearest first and fastest first, so no oncoming vehicle catches up with the one ahead.
        speeds = np.sort(rng.uniform(*cfg.oncoming_speed, size=count))[::-1]
        meet = rng.uniform(*cfg.oncoming_first_meet)  # [s]
        gaps = rng.uniform(*cfg.oncoming_gap, size=max(count - 1, 0))  # [m]
        if count:
            first = EGO_START_X + (v0 + speeds[0]) * meet
            xs = first + np.concatenate([[0.0], np.cumsum(gaps)])
            for x_j, v_j in zip(xs, speeds, strict=True):
                position = np.array([x_j, ONCOMING_LANE_Y])
                oncoming.append(
                    traffic_vehicle(cfg.traffic.oncoming, self.road, position, np.pi, v_j)
                )
        # drawn after the scene, so a family without stops draws what it always drew
        profile = StopProfile.sample(rng, cfg, lead_speed) if cfg.lead_stop else None
        for x in lead_xs:
            position = np.array([x, EGO_LANE_Y])
            lead = traffic_vehicle(cfg.traffic.leads, self.road, position, 0.0, lead_speed, profile)
            lead.color = VehicleGraphics.BLUE
            self._others.append(lead)
        self._n_leads = len(self._others)  # the leads, then the oncoming vehicles
        self._others.extend(oncoming)
        self.road.vehicles.extend(self._others)
        # drawn last too, so a family without a surge or a pull-out draws what it always drew
        self._surge_speed = rng.uniform(*cfg.oncoming_surge) if cfg.oncoming_surge[1] > 0 else 0.0
        self._surged = False
        if cfg.ego_pull_out[1] > 0 or cfg.ego_pull_out_heading[1] > 0:
            ego.position[1] -= rng.uniform(*cfg.ego_pull_out)  # left is -y in the world
            ego.heading -= rng.uniform(*cfg.ego_pull_out_heading)

    # --- per control step ----------------------------------------------------------------------

    def advance(self, action: np.ndarray) -> tuple[float, bool, bool]:
        """``step`` without the observation and the info: (reward, terminated, truncated).
        PlanEnv runs the control steps of a plan with it, reads each one's ``reward_terms``,
        and observes and builds the info once at the end, since nobody reads those in between
        (the observation was a fifth of a control step's cost, the info 14 us)."""
        self.time += 1 / self.config["policy_frequency"]
        self._simulate(action)
        if self.render_mode == "human":
            self.render()
        return self._reward(action), self._is_terminated(), self._is_truncated()

    def reward_terms(self) -> dict[str, float]:
        """The last control step's named reward terms (read-only; ``info["rewards"]`` copies)."""
        return self._terms

    def info(self, action: np.ndarray) -> dict:
        """The info ``step`` returns after its control step with ``action``."""
        return self._info(None, action)

    def observe(self) -> np.ndarray:
        """The observation of the current state, as ``step`` returns it."""
        return self.observation_type.observe()

    def _simulate(self, action: np.ndarray | None = None) -> None:
        self._vary_lead_speed()
        self._start_surge()
        super()._simulate(action)
        self._update_episode()

    def _start_surge(self) -> None:
        """``oncoming_surge``: once the ego pulls out past the trigger, every oncoming vehicle
        speeds up by the episode's surge (once per episode)."""
        if self._surged or self._surge_speed <= 0:
            return
        offset = EGO_LANE_Y - float(self.vehicle.position[1])  # [m] left of the lane centre
        if offset < self.scenario.oncoming_surge_trigger:
            return
        self._surged = True
        for vehicle in self._others[self._n_leads :]:
            vehicle.speed_up(vehicle.speed + self._surge_speed, self.scenario.oncoming_surge_accel)

    def _vary_lead_speed(self) -> None:
        """IDM leads with a ``lead_speed_period``: the first lead's desired speed is redrawn
        every period (from the seeded generator, after the scene's own draws)."""
        period = self.scenario.traffic.lead_speed_period
        first = self._others[0]
        if not (period > 0 and isinstance(first, ReactiveVehicle)):
            return
        every = max(round(period / self.dt), 1)  # [control steps]
        if self._control_steps and self._control_steps % every == 0:
            first.target_speed = float(self.np_random.uniform(*self.scenario.lead_speed))

    def _update_episode(self) -> None:
        """Advance the episode bookkeeping once per control step (rewards, metrics, outcome)."""
        ego, dt = self.vehicle, self.dt
        x, y = float(ego.position[0]), float(ego.position[1])
        speed, heading = float(ego.speed), float(ego.heading)
        accel = (speed - self._prev_speed) / dt
        jerk = (accel - self._prev_accel) / dt
        yaw_rate = float(np.angle(np.exp(1j * (heading - self._prev_heading)))) / dt
        self._prev_speed, self._prev_heading, self._prev_accel = speed, heading, accel
        self._control_steps += 1

        progress = max(x - self._best_x, 0.0)
        self._best_x = max(self._best_x, x)
        self._in_oncoming = y < CENTRE_LINE_Y
        new_collision = bool(ego.crashed) and not self._collided
        self._collided = self._collided or bool(ego.crashed)
        if new_collision:
            self._collision_kind = 1 + COLLISION_KINDS.index(self._classify_collision())
        new_offroad = not (ROAD_Y_MIN <= y <= ROAD_Y_MAX) and not self._offroad
        self._offroad = self._offroad or new_offroad
        completed = x >= self.goal_x and not self._reached
        self._reached = self._reached or completed

        others = [(v.position[0], v.position[1], v.velocity[0]) for v in self._others]
        ego_row = (x, y, speed * np.cos(heading))  # vehicle_states' values, without its arrays
        ttc = time_to_collision(ego_row, others, VEHICLE_LENGTH, VEHICLE_WIDTH)
        self._stats.update(dt, speed, accel, jerk, yaw_rate, self._in_oncoming, ttc)
        self._terms = {
            "progress": progress / 100.0,
            "collision": float(new_collision),
            "offroad": float(new_offroad),
            "oncoming_lane": dt if self._in_oncoming else 0.0,
            "jerk": (jerk / JERK_SCALE) ** 2 * dt,
            "completion": float(completed and not (self._collided or self._offroad)),
        }

    def _classify_collision(self) -> str:
        """The kind of the ego's collision, with the nearest vehicle it crashed into."""
        ego = self.vehicle
        hit = [v for v in self._others if v.crashed]
        if not hit:
            return "other"
        other = min(hit, key=lambda v: float(np.linalg.norm(v.position - ego.position)))
        return classify_collision(
            float(ego.position[0]),
            bool(ego.position[1] >= CENTRE_LINE_Y),
            float(other.position[0]),
            other in self._others[self._n_leads :],
        )

    def _rewards(self, action: np.ndarray | None) -> dict[str, float]:
        """Named reward terms of the last control step (definitions: ``RewardConfig``)."""
        return dict(self._terms)

    def _reward(self, action: np.ndarray | None) -> float:
        weights = self.scenario.reward
        return float(sum(getattr(weights, k) * v for k, v in self._terms.items()))

    def _is_terminated(self) -> bool:
        return self._collided or self._offroad or self._reached

    def _is_truncated(self) -> bool:
        return self._control_steps * self.dt >= self.scenario.time_limit - 1e-9

    def _info(self, obs: np.ndarray | None, action: np.ndarray | None = None) -> dict:
        info = super()._info(obs, action)
        rc = self.route_completion()
        success = self._reached and not (self._collided or self._offroad)
        ended = self._is_terminated()
        info.update(
            success=success,
            collided=self._collided,
            collision_kind=self._collision_kind,
            offroad=self._offroad,
            timeout=self._is_truncated() and not ended,
            route_completion=rc,
            driving_score=driving_score(
                rc, self._collided, self._offroad, self._stats.oncoming_time
            ),
            efficiency=self._stats.efficiency,
            comfort=self._stats.comfort,
            oncoming_time=self._stats.oncoming_time,
            min_ttc=self._stats.min_ttc,
            elapsed=self._control_steps * self.dt,
            in_oncoming_lane=self._in_oncoming,
            family_id=self.family_id,
        )
        return info

    # --- state access for the observation, the expert and the metrics --------------------------

    def route_completion(self) -> float:
        """[%] furthest progress along the route."""
        done = (self._best_x - EGO_START_X) / self.scenario.route_length
        return float(100.0 * min(max(done, 0.0), 1.0))

    def route_left_fraction(self) -> float:
        return 1.0 - self.route_completion() / 100.0

    def time_left_fraction(self) -> float:
        return max(1.0 - self._control_steps * self.dt / self.scenario.time_limit, 0.0)

    @property
    def others(self) -> list[Vehicle]:
        """The non-ego vehicles: leads first (nearest first), then oncoming."""
        return self._others

    def vehicle_states(self) -> tuple[np.ndarray, np.ndarray]:
        """-> ego (6,) [x, y, vx, vy, heading, accel], others (M, 5) [x, y, vx, vy, heading].

        World frame, SI units; the true states (the expert is privileged).
        """
        ego = self.vehicle
        c, s = np.cos(ego.heading), np.sin(ego.heading)
        ego_state = np.array(
            [
                ego.position[0],
                ego.position[1],
                ego.speed * c,
                ego.speed * s,
                ego.heading,
                self._prev_accel,
            ]
        )
        if not self._others:
            return ego_state, np.zeros((0, 5))
        others = np.array(
            [(*v.position, *v.velocity, v.heading) for v in self._others], dtype=np.float64
        )
        return ego_state, others

    def other_accelerations(self) -> np.ndarray:
        """(M,) [m/s^2] each other vehicle's acceleration over the last step, rows as in
        ``vehicle_states`` (the observation's brake lights; the expert's braking-lead rule)."""
        return np.array([v.action["acceleration"] for v in self._others], dtype=np.float64)
