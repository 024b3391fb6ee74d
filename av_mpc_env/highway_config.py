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
#: highway-env config keys read live by its viewer (editing them needs no reset). Not
#: ``show_trajectories`` (highway-env 1.12 reads it nowhere) nor ``manual_control`` (read only in
#: highway-env's own step loop, which this env replaces; its keyboard handler ignores this
#: action type): edits of those did nothing, so they are refused as keys this env does not use.
LIVE_KEYS = frozenset({"render_agent", "offscreen_rendering", "real_time_rendering"})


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

    An edit of highway-env's ``screen_width`` (a :data:`RENDER_KEYS` key) and one inside our
    ``render`` entry before the same reset both apply: the ``render`` entry is the whole
    section, so the highway-env keys go on top of it (taken the other way round, the entry
    replaced the ``screen_width`` edit without a word).

    :raises ConfigError: a key was deleted, an edited key is not a setting of the env (it
        would be ignored), or a highway-env key and our ``render`` entry were both set to
        different values of one field.
    """
    removed = sorted(set(synced) - set(config))
    if removed:
        raise ConfigError(f"key(s) {removed} were deleted; change settings with "
                          "env.unwrapped.configure({...}) or gym.make(id, config={...})")
    overrides: dict[str, Any] = {}
    render_keys: dict[str, Any] = {}
    for key, value in config.items():
        if key in synced and synced[key] == value:
            continue
        if key in RENDER_KEYS:
            render_keys[key] = value
        elif key in SCENARIO_KEYS and key != "scenario":
            overrides[key] = value
        elif key not in LIVE_KEYS:
            raise ConfigError(
                f"[{key!r}] is not a setting of this env (it would be ignored); "
                f"settings: {', '.join(sorted(SCENARIO_KEYS - {'scenario'}))}; "
                "set them with env.unwrapped.configure({...}) or gym.make(id, config={...})"
            )
    if render_keys:
        render = overrides.get("render")
        if render is not None and not isinstance(render, dict):
            return overrides  # validation refuses the entry itself (expected a mapping)
        render = dict(render or {})
        before = synced.get("render")
        for key, value in render_keys.items():
            name = RENDER_KEYS[key]
            edited = name in render and isinstance(before, dict) and to_dict(render[name]) != to_dict(before.get(name))
            if edited and to_dict(render[name]) != to_dict(value):  # the same value twice is one edit
                raise ConfigError(
                    f"[{key!r}] = {value!r} and ['render'][{name!r}] = {render[name]!r} were both edited; "
                    "they are one setting: edit one of them"
                )
            render[name] = value
        overrides["render"] = render
    return overrides
