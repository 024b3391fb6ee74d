"""highway-env's ``env.config`` dict <-> the validated :class:`~av_mpc_env.env_config.ScenarioConfig`.

highway-env keeps an env's settings in the plain dict ``env.unwrapped.config`` and lets users
edit it. A scenario env keeps that dict in step with its validated config
(:func:`highway_config`) and turns the edits made since into validated overrides at the next
reset (:func:`config_edits`), so that an edit is never silently ignored.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from av_mpc_env.config import ConfigError, to_dict
from av_mpc_env.env_config import ScenarioConfig

SCENARIO_KEYS = frozenset(f.name for f in dataclasses.fields(ScenarioConfig))
#: highway-env config keys that mirror ``ScenarioConfig.render``
RENDER_KEYS = {"screen_width": "screen_width", "screen_height": "screen_height", "scaling": "scaling",
               "centering_position": "centering_position"}
#: highway-env config keys read live by its viewer (editing them needs no reset)
LIVE_KEYS = frozenset({"show_trajectories", "render_agent", "offscreen_rendering", "manual_control",
                       "real_time_rendering"})


def highway_config(c: ScenarioConfig) -> dict[str, Any]:
    """The entries of highway-env's config dict that ``c`` sets: every scenario key, plus the
    highway-env keys that mirror ours (frequencies and the viewer's size and scaling)."""
    return {
        **to_dict(c),
        "simulation_frequency": c.simulation_frequency,
        "policy_frequency": c.policy_frequency,
        "screen_width": c.render.screen_width,
        "screen_height": c.render.screen_height,
        "scaling": c.render.scaling,
        "centering_position": list(c.render.centering_position),
    }


def config_edits(config: dict[str, Any], synced: dict[str, Any]) -> dict[str, Any]:
    """The overrides that the edits of ``config`` since it was ``synced`` ask for.

    :raises ConfigError: a key was deleted, or an edited key is not a setting of the env (it
        would be ignored).
    """
    removed = sorted(set(synced) - set(config))
    if removed:
        raise ConfigError(f"key(s) {removed} were deleted; change settings with "
                          "env.unwrapped.configure({...}) or gym.make(id, config={...})")
    overrides: dict[str, Any] = {}
    for key, value in config.items():
        if key in synced and synced[key] == value:
            continue
        if key in RENDER_KEYS:
            overrides.setdefault("render", {})[RENDER_KEYS[key]] = value
        elif key in SCENARIO_KEYS and key != "scenario":
            overrides[key] = value
        elif key not in LIVE_KEYS:
            raise ConfigError(
                f"[{key!r}] is not a setting of this env (it would be ignored); "
                f"settings: {', '.join(sorted(SCENARIO_KEYS - {'scenario'}))}; "
                "set them with env.unwrapped.configure({...}) or gym.make(id, config={...})"
            )
    return overrides
