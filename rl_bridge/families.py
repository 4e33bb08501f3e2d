"""Families named in configs: built-in names or scenario YAML paths, checked by their role.

The pipeline's rules are about roles, not names (envs.scenario): demonstrations and data
aggregation only from ``demo`` families, fine-tuning never on a ``held_out`` one. Every check
loads the family, so a broken file fails here, in one line naming the config key and the file.
"""

from __future__ import annotations

from collections.abc import Sequence

from envs.scenario import (
    FAMILY_ROLES,
    ROLES,
    ScenarioConfig,
    ScenarioError,
    family_name,
    load_scenario,
)
from rl_bridge.errors import ConfigError

TRAINABLE = ("demo", "train")
WHY = {
    ("demo",): "demonstrations come only from role: demo families",
    TRAINABLE: "a held_out family is never trained on",
}


def load_families(
    specs: Sequence[str], key: str, roles: tuple[str, ...] = ROLES
) -> list[ScenarioConfig]:
    """The scenarios of ``specs`` (names or paths); a ConfigError naming ``key`` for an unknown
    name, a broken file, a name given twice, or a role outside ``roles``."""
    if not specs:
        raise ConfigError(f"config key '{key}': name at least one family")
    scenarios = []
    for spec in specs:
        try:
            scenario = load_scenario(spec)
        except ScenarioError as exc:
            raise ConfigError(f"config key '{key}': {exc}") from None
        if scenario.role not in roles:
            allowed = [f for f, role in FAMILY_ROLES.items() if role in roles]
            raise ConfigError(
                f"config key '{key}': {family_name(spec)!r} has role {scenario.role}; "
                f"{WHY.get(roles, 'allowed roles: ' + ', '.join(roles))} "
                f"(built-in: {', '.join(allowed)})"
            )
        scenarios.append(scenario)
    names = [s.name for s in scenarios]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"config key '{key}': {twice} named more than once")
    return scenarios
