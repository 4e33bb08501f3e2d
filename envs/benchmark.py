"""Env speed: the project's observation against highway-env's stock Kinematics, side by side.

Both variants run the same scenario, the same seeds and the same expert plans through the same
controller (the observation does not change the dynamics, so the episodes are identical); they
alternate episode by episode so a load change on the machine hits both. Only ``env.step`` of the
10 Hz OvertakingEnv is timed, so "ms per control step" is simulation + observation + bookkeeping.
``expert_plans_per_s`` times the expert's planning calls on the project variant.
The traffic models are timed the same way: the project variant (scripted traffic) against the
same family with every other vehicle an IDM driver (``traffic: idm`` for leads and oncoming); the
episodes differ there, as reactive drivers change them, so the figure is per control step.
"""

from __future__ import annotations

import time
from dataclasses import replace

from envs.control import PlanTracker
from envs.expert import Expert
from envs.overtaking import OvertakingEnv
from envs.scenario import TrafficConfig, load_scenario

STOCK_OBSERVATION = {
    "type": "Kinematics",
    "vehicles_count": 11,
    "features": ["presence", "x", "y", "vx", "vy", "cos_h", "sin_h"],
    "absolute": False,
    "see_behind": True,
}


def _episode(env: OvertakingEnv, seed: int, control_steps: int) -> tuple[float, int, float, int]:
    """-> (seconds in env.step, control steps, seconds planning, plans) for one expert episode."""
    expert, tracker = Expert(), PlanTracker()
    env.reset(seed=seed)
    step_s = plan_s = 0.0
    steps = plans = 0
    done = False
    while not done:
        ego = env.vehicle
        if steps % control_steps == 0:
            t0 = time.perf_counter()
            plan = expert(None, env)
            plan_s += time.perf_counter() - t0
            plans += 1
            tracker.set_plan(plan, ego.position, ego.heading)
        action = tracker.action(ego.position, ego.heading, ego.speed, env.dt)
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        step_s += time.perf_counter() - t0
        steps += 1
        done = terminated or truncated
    return step_s, steps, plan_s, plans


def bench_env(
    family: str = "oncoming", episodes: int = 6, seed: int = 0, control_steps: int = 5
) -> dict[str, float]:
    """-> {"project_ms_per_step", "stock_ms_per_step", "speedup", "expert_plans_per_s",
    "idm_ms_per_step", "idm_cost_ratio"} (idm: the project variant with IDM traffic)."""
    scenario = load_scenario(family)
    variants = {
        "project": OvertakingEnv(scenario),
        "stock": OvertakingEnv(scenario, config={"observation": STOCK_OBSERVATION}),
        "idm": OvertakingEnv(replace(scenario, traffic=TrafficConfig("idm", "idm"))),
    }
    totals = {name: [0.0, 0] for name in variants}
    plan_s, plans = 0.0, 0
    for i in range(episodes):
        for name, env in variants.items():
            s, n, ps, pn = _episode(env, seed + i, control_steps)
            totals[name][0] += s
            totals[name][1] += n
            if name == "project":
                plan_s, plans = plan_s + ps, plans + pn
    project_ms = 1e3 * totals["project"][0] / totals["project"][1]
    stock_ms = 1e3 * totals["stock"][0] / totals["stock"][1]
    idm_ms = 1e3 * totals["idm"][0] / totals["idm"][1]
    return {
        "project_ms_per_step": project_ms,
        "stock_ms_per_step": stock_ms,
        "speedup": stock_ms / project_ms,
        "expert_plans_per_s": plans / plan_s,
        "idm_ms_per_step": idm_ms,
        "idm_cost_ratio": idm_ms / project_ms,
    }
