"""Validated configuration of the alternating-minimization MPC (Babu et al., ACC 2019).

The YAML files ``configs/agents/{am-mpc,am-mpc-no-actuator,joint-mpc}.yaml`` are loaded with
:func:`load_am_config` into the frozen dataclasses below; every field carries its allowed range
(:func:`av_mpc_env.config.spec`), and a bad value raises :class:`ConfigError` naming the key.

[paper] numbers: dt = 0.1 s, N = 50, v_max = 25 m/s, a_max = 4 m/s^2, a_min = -6 m/s^2,
perception range 70 m. Everything else is [ours] (the paper gives no other numbers).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from agents.actuator_id import SysIdConfig  # shared with the speed-shaping agents
from agents.qp.backends import CHAINS
from agents.safety import SafetyConfig
from av_mpc_env.config import ConfigError, from_dict, spec

__all__ = [
    "AMActuatorModelConfig",
    "AMConfig",
    "AMTaskConfig",
    "ConfigError",
    "CostConfig",
    "IterationConfig",
    "LimitsConfig",
    "ObstacleConfig",
    "SysIdConfig",
    "load_am_config",
]


@dataclass(frozen=True)
class AMActuatorModelConfig:
    """Commanded -> actual velocity model used *inside* the MPC.

    ``model``:
      * ``none`` — the paper's conventional eq. (2): the commanded speed is realised at once,
        i.e. v[i+1] = v_c[i] (piecewise-constant acceleration over one step).
      * ``first_order`` — the paper's proposed eq. (3) in our form:
        v[i+1] = alpha v[i] + (1 - alpha) v_c[i - d], alpha = exp(-dt / tau), with ``tau_s``
        and ``dead_time_s`` (d = dead_time / dt steps, the nearest whole number, halves up as in the
        environment: :func:`av_mpc_env.config.nearest_steps`) taken from this config.
      * ``identified`` — first_order with tau and dead time fitted by :mod:`agents.actuator_id`
        on a copy of the environment at the first :meth:`reset` (``tau_s`` is the fallback if
        the identification cannot run, e.g. no env id in the reset info).
    """

    model: str = spec("identified", choices=("none", "first_order", "identified"))
    tau_s: float = spec(0.5, lo=0.0, hi=5.0, lo_open=True, doc="time constant [s]")
    dead_time_s: float = spec(0.0, lo=0.0, hi=1.0, doc="pure delay [s]")


@dataclass(frozen=True)
class LimitsConfig:
    """Physical bounds of the planned motion (SI units)."""

    v_max_mps: float = spec(25.0, lo=0.0, hi=60.0, lo_open=True)
    a_min_mps2: float = spec(-6.0, lo=-15.0, hi=0.0)
    a_max_mps2: float = spec(4.0, lo=0.0, hi=10.0, lo_open=True)
    curvature_max_1pm: float = spec(0.15, lo=0.0, hi=1.0, lo_open=True, doc="|yaw rate| <= kappa v")
    yaw_rate_max_radps: float = spec(0.5, lo=0.0, hi=3.0, lo_open=True)
    yaw_accel_max_radps2: float = spec(1.0, lo=0.0, hi=10.0, lo_open=True)


@dataclass(frozen=True)
class CostConfig:
    """Weights of the common objective J = J_lat + J_lon + J_goal + slack penalties [ours].

    Each layer minimizes J over its own block of controls (block-coordinate descent), so the
    "layer costs" J_theta and J_v are J with the other block held fixed.
    """

    lateral_y: float = spec(0.5, lo=0.0, doc="sum (y - y_target)^2 [1/m^2]")
    heading: float = spec(20.0, lo=0.0, doc="sum theta^2 (lane direction is 0)")
    yaw_rate: float = spec(20.0, lo=0.0, doc="sum theta_d^2")
    yaw_accel: float = spec(5.0, lo=0.0, doc="sum theta_dd^2")
    speed: float = spec(0.5, lo=0.0, doc="sum (v - v_desired)^2")
    accel: float = spec(0.5, lo=0.0, doc="sum a^2")
    jerk: float = spec(0.5, lo=0.0, doc="sum jerk^2")
    command_rate: float = spec(0.02, lo=0.0, doc="sum ((v_c[i+1] - v_c[i]) / dt)^2")
    command_step: float = spec(
        0.0,
        lo=0.0,
        doc="((v_c[0] - the last issued command) / dt)^2: the change of the applied command from one "
        "decision to the next, which a first-order speed lag turns into an acceleration step of "
        "(change) / tau (command_rate sees only the changes inside the plan)",
    )
    goal_x: float = spec(0.005, lo=0.0, doc="(x_N - x_f)^2, eq. (8)")
    goal_y: float = spec(2.0, lo=0.0, doc="(y_N - y_f)^2, eq. (8)")
    goal_heading: float = spec(50.0, lo=0.0, doc="(theta_N - theta_f)^2, eq. (8)")
    goal_accel_mps2: float = spec(1.0, lo=0.0, lo_open=True, doc="ramp of the reference x_f")
    slack: float = spec(1.0e4, lo=0.0, lo_open=True, doc="w_theta = w_v, L1 on collision slack")
    road_slack: float = spec(1.0e4, lo=0.0, lo_open=True, doc="L1 on road-edge slack [1/m]")


@dataclass(frozen=True)
class ObstacleConfig:
    """Obstacle selection, prediction and collision ellipses [ours]."""

    max_count: int = spec(6, lo=0, hi=20, doc="fixed number of obstacle slots")
    compact_rows: bool = spec(
        True,
        doc="one persistent QP per number of present obstacles, without the always-true rows "
        "of absent slots (same optimum, smaller KKT system); false: one QP with max_count slots",
    )
    range_m: float = spec(70.0, lo=0.0, lo_open=True, doc="[paper] perception range")
    prediction: str = spec(
        "constant_acceleration",
        choices=("constant_velocity", "constant_acceleration"),
        doc="other vehicles from their observed speed and realised acceleration (held until they "
        "stop), or at their observed speed",
    )
    margin_long_m: float = spec(1.0, lo=0.0, hi=20.0)
    margin_lat_m: float = spec(0.3, lo=0.0, hi=2.0)
    headway_s: float = spec(0.6, lo=0.0, hi=3.0, doc="speed-dependent longitudinal margin")
    road_margin_m: float = spec(0.0, lo=-2.0, hi=2.0, doc="extra clearance to the road edges")
    stop_margin_m: float = spec(0.5, lo=0.0, hi=20.0, doc="front bumper stays this far behind a red line")


@dataclass(frozen=True)
class IterationConfig:
    """Alternation / sequential-convex-programming settings."""

    max_iterations: int = spec(6, lo=1, hi=100)
    epsilon: float = spec(1.0e-3, lo=0.0, lo_open=True, doc="relative cost change to stop")
    convergence: str = spec(
        "step",
        choices=("step", "lagged"),
        doc="AM stop test: step = the latest angular and velocity steps each changed J by < "
        "epsilon (the joint SCP's test); lagged = each layer's J vs its value one iteration earlier",
    )
    heading_trust_rad: float = spec(0.1, lo=0.0, hi=3.2, lo_open=True)
    velocity_trust_mps: float = spec(3.0, lo=0.0, hi=50.0, lo_open=True, doc="joint only")
    stop_when_collision_free: bool = spec(
        False, doc="also stop once the true-model plan is collision free (the paper's clause)"
    )
    lane_change_start: bool = spec(
        True,
        doc="[ours] when the plan from the warm start accelerates or brakes harder than "
        "lane_change_trigger_mps2 and the corridor has room one lane over, solve again from a guess "
        "that changes lane and keep the plan with the lower J (the alternation is local: about an "
        "in-lane iterate the collision rows have no lateral gradient, so it never finds the swerve)",
    )
    lane_change_trigger_mps2: float = spec(
        1.0, lo=0.0, hi=15.0, doc="peak |planned acceleration| [m/s^2] above which the lane-change start is tried"
    )
    lane_change_offset_m: float = spec(
        4.0, lo=0.5, hi=10.0, doc="lateral offset of the lane-change guess [m] (one lane width of the project's roads)"
    )
    solver: str = spec("fast", choices=("fast", "cvxpy"), doc="fast = persistent QP (agents.qp), cvxpy = problem.solve")
    backend: str = spec(
        "clarabel", choices=CHAINS, doc="QP backend of the fast path, or a chain first+fallback (agents.qp)"
    )
    max_solver_iterations: int = spec(50, lo=5, hi=500)


@dataclass(frozen=True)
class AMTaskConfig:
    """When to come back after an overtake [ours; the task only names the two lanes]: once the
    ego has reached ``target_lane``, it targets ``return_lane`` as soon as no vehicle in that
    lane comes within [-clear_behind, +clear_ahead] of the ego (centre distance) over the
    horizon, predicting both at constant speed."""

    return_clear_behind_m: float = spec(15.0, lo=0.0, hi=200.0)
    return_clear_ahead_m: float = spec(30.0, lo=0.0, hi=200.0)
    reached_tolerance_m: float = spec(1.0, lo=0.0, lo_open=True, hi=4.0)
    corridor: str = spec("road", choices=("task_lanes", "road"), doc="lateral range allowed")


@dataclass(frozen=True)
class AMConfig:
    """Whole agent config (one YAML file)."""

    name: str = spec("am-mpc")
    method: str = spec("am", choices=("am", "joint"), doc="alternating minimization or joint SCP")
    dt_s: float = spec(0.1, lo=0.0, hi=1.0, lo_open=True, doc="[paper] MPC step")
    horizon: int = spec(50, lo=2, hi=200, doc="[paper] N")
    slack_structure: str = spec(
        "per_step",
        choices=("per_step", "per_family", "per_block"),
        doc="[paper] per_step: one collision / road / stop slack per step; [ours] per_family: one "
        "per family over the horizon, weighted by N (a condensed layer QP has N + 3 variables); "
        "[ours] per_block: one per family and block of horizon steps (slack_blocks blocks, each "
        "weighted by its length: N + 3 slack_blocks variables), so that a violation far ahead "
        "does not relax the near rows (within a block it still does: rougher than per_step in "
        "lane-change, see the README's QP backends section)",
    )
    slack_blocks: int = spec(
        5, lo=1, hi=200, doc="[ours] horizon blocks of slack_structure per_block (at most the horizon)"
    )
    actuator: AMActuatorModelConfig = field(default_factory=AMActuatorModelConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    cost: CostConfig = field(default_factory=CostConfig)
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    iteration: IterationConfig = field(default_factory=IterationConfig)
    sysid: SysIdConfig = field(default_factory=SysIdConfig)
    task: AMTaskConfig = field(default_factory=AMTaskConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)

    def validate(self, where: str) -> None:
        it = self.iteration
        if it.solver == "cvxpy" and it.backend != "clarabel":  # CvxpyQP solves with Clarabel only
            raise ConfigError(
                f"{where}.iteration.backend: {it.backend!r} needs iteration.solver 'fast' "
                "(solver 'cvxpy' calls problem.solve with Clarabel); allowed with cvxpy: 'clarabel'"
            )
        if self.actuator.dead_time_s >= self.horizon * self.dt_s:
            raise ConfigError(f"{where}.actuator.dead_time_s: must be shorter than the horizon")
        if self.slack_structure == "per_block" and self.slack_blocks > self.horizon:
            raise ConfigError(
                f"{where}.slack_blocks: {self.slack_blocks} blocks for a horizon of {self.horizon} steps; "
                f"allowed 1..{self.horizon}"
            )

    def slack_block_lengths(self) -> tuple[int, ...]:
        """Horizon steps per slack variable of each family, in step order (sum = horizon):
        N ones (per_step), (N,) (per_family), or ``slack_blocks`` near-equal blocks, the
        longer ones first (per_block)."""
        n = {"per_step": self.horizon, "per_family": 1}.get(self.slack_structure, self.slack_blocks)
        short, extra = divmod(self.horizon, n)
        return tuple(short + (1 if b < extra else 0) for b in range(n))


def load_am_config(data: dict[str, Any] | AMConfig | None, where: str = "am-mpc config") -> AMConfig:
    """Build an :class:`AMConfig` from a mapping (e.g. the agent's YAML merged with overrides)."""
    return from_dict(AMConfig, data, where)
