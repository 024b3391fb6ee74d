"""The env that runs every scenario: :class:`~av_mpc_env.scenarios.base.ScenarioEnv`.

Scenarios are YAML files (``configs/scenarios/``) in :mod:`av_mpc_env.registry`; a subclass of
:class:`ScenarioEnv` is needed only for custom Python behaviour (``register_scenario(..., cls=)``).
"""

from av_mpc_env.scenarios.base import ScenarioEnv

__all__ = ["ScenarioEnv"]
