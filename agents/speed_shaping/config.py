"""Validated configuration of the speed-profile-shaping agents (Mizushima et al., IFAC 2019).

Defaults are the paper's Table 1 wherever the paper gives a value; values the paper does not
give are marked "(not in the paper)" with the reason for the choice. The YAML files in
``configs/agents/`` repeat these defaults so that a run's resolved config is self-describing.

Units: SI (m, s, m/s, m/s^2, m/s^3).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from agents.actuator_id import SysIdConfig
from agents.qp.backends import CHAINS
from agents.safety import SafetyConfig
from av_mpc_env.config import ConfigError, spec

#: Slack variants of the soft constraints (12)-(13).
SLACK_VARIANTS = ("multiple", "constant", "none")


@dataclass(frozen=True)
class ReferenceConfig:
    """Upper-level controller: CC (eq. 3-4), ACC (eq. 5-7) and their combination."""

    # --- CC (eq. 3-4) ---
    a_r_mps2: float = spec(-0.981, lo=-5.0, hi=-0.05, doc="constant target deceleration a_r for a stop line")
    a_accel_mps2: float = spec(
        0.981, lo=0.05, hi=5.0, doc="target acceleration towards the cruise speed (Fig. 4a; value not in the paper)"
    )
    v_bar_stop_mps: float = spec(0.5 / 3.6, lo=0.0, hi=5.0, doc="velocity limit at the stop line while red (0.5 km/h)")
    stop_zone_m: float = spec(
        2.0, lo=0.0, hi=50.0, doc="the stop-line velocity limit applies where the target is this close to the stop point"
    )
    stop_margin_m: float = spec(
        0.5, lo=0.0, hi=10.0, doc="target stop point this far behind the distance limit (not in the paper)"
    )
    # --- ACC (eq. 5-7) ---
    t_thw_s: float = spec(3.3, lo=0.0, hi=10.0, doc="constant time headway t_THW")
    t_ttc_s: float = spec(0.3, lo=0.0, hi=10.0, doc="constant time-to-collision term t_TTC")
    ds_bar_m: float = spec(5.0, lo=0.0, hi=50.0, doc="target gap at standstill dS_bar")
    k_s: float = spec(0.4, lo=0.0, hi=10.0, doc="gap gain K_S [1/s^2]")
    k_v: float = spec(0.35, lo=0.0, hi=10.0, doc="relative-speed gain K_v [1/s]")
    d_bar_gap_m: float = spec(5.0, lo=0.0, hi=50.0, doc="d_bar_acc: this far behind the leader's rear bumper")
    leader_prediction: str = spec(
        "constant_acceleration",
        choices=("constant_acceleration", "constant_velocity"),
        doc="constant_acceleration: the leader keeps its current acceleration until it stops (never reverses)",
    )


@dataclass(frozen=True)
class MPCConfig:
    """The MPC of Sec. 3: model (2), constraints (8)-(13), cost (16). Table 1 defaults."""

    horizon_s: float = spec(7.0, lo=0.5, hi=30.0, lo_open=False, doc="prediction horizon T_H")
    n_steps: int = spec(30, lo=2, hi=400, doc="prediction steps N (dt_h = horizon_s / n_steps)")
    a_max_mps2: float = spec(1.471, lo=0.0, hi=10.0, doc="hard upper acceleration limit (10)")
    a_min_mps2: float = spec(
        -1.96, lo=-10.0, hi=0.0, doc="hard lower acceleration limit (10); set -0.981 to reproduce the infeasibility remark"
    )
    a_s_max_mps2: float = spec(0.981, lo=0.0, hi=10.0, doc="comfortable acceleration bound (12)")
    a_s_min_mps2: float = spec(-0.981, lo=-10.0, hi=0.0, doc="comfortable deceleration bound (12)")
    u_max_mps3: float = spec(5.0, lo=0.0, hi=100.0, doc="hard jerk limit (11) (not in the paper)")
    u_min_mps3: float = spec(-5.0, lo=-100.0, hi=0.0, doc="hard jerk limit (11) (not in the paper)")
    u_s_max_mps3: float = spec(0.909, lo=0.0, hi=100.0, doc="comfortable jerk bound (13)")
    u_s_min_mps3: float = spec(-1.25, lo=-100.0, hi=0.0, doc="comfortable jerk bound (13)")
    v_min_mps: float = spec(0.0, lo=0.0, hi=50.0, doc="lower velocity limit (9): no reversing")
    q_diag: tuple[float, float, float] = spec((0.002, 0.05, 1.0), lo=0.0, doc="Q = diag(q_d, q_v, q_a)")
    r: float = spec(0.005, lo=0.0, lo_open=True, doc="input weight R")
    q_a: float = spec(600.0, lo=0.0, lo_open=True, doc="acceleration-slack weight Q_a")
    q_u: float = spec(900.0, lo=0.0, lo_open=True, doc="jerk-slack weight Q_u")
    backend: str = spec("fast", choices=("fast", "cvxpy"), doc="fast: persistent solver on extracted data")
    solver: str = spec(
        "clarabel", choices=CHAINS, doc="QP backend or chain first+fallback (dense: condensed QP, DAQP)"
    )

    def validate(self, where: str) -> None:
        """Cross-field checks: every band must be non-empty and comfort inside hard limits."""
        pairs = [
            ("a_min_mps2", "a_max_mps2"),
            ("a_s_min_mps2", "a_s_max_mps2"),
            ("u_min_mps3", "u_max_mps3"),
            ("u_s_min_mps3", "u_s_max_mps3"),
        ]
        for lo, hi in pairs:
            if getattr(self, lo) >= getattr(self, hi):
                raise ConfigError(f"{where}.{lo}: must be below {hi} ({getattr(self, lo)} >= {getattr(self, hi)})")
        inside = [("a_min_mps2", "a_s_min_mps2"), ("a_s_max_mps2", "a_max_mps2"),
                  ("u_min_mps3", "u_s_min_mps3"), ("u_s_max_mps3", "u_max_mps3")]
        for lo, hi in inside:  # the comfort bands (12)-(13) lie inside the hard limits (10)-(11)
            if getattr(self, lo) > getattr(self, hi):
                raise ConfigError(
                    f"{where}.{lo if lo.startswith(('a_s', 'u_s')) else hi}: the comfort bound must lie inside "
                    f"the hard limit ({lo} {getattr(self, lo)} > {hi} {getattr(self, hi)})"
                )
        if self.backend == "cvxpy" and self.solver not in ("clarabel", "piqp"):
            # the condensed dense QP exists on the fast path (agents.qp) only
            raise ConfigError(f"{where}.solver: {self.solver!r} needs backend 'fast' (cvxpy: clarabel or piqp)")

    @property
    def dt_h(self) -> float:
        """Horizon step [s]."""
        return self.horizon_s / self.n_steps


@dataclass(frozen=True)
class ActuatorModelConfig:
    """The ego's acceleration actuator as the agent models it (``actuator:``; not in the paper).

    ``model``: ``first_order`` - lag ``tau_s`` after ``dead_time_s`` from this config;
    ``identified`` - both fitted at reset on a copy of the env (:mod:`agents.actuator_id`,
    ``tau_s``/``dead_time_s`` are the fallback when the reset info names no env);
    ``none`` - no compensation (the plan's acceleration is commanded as is).
    The lag is inverted exactly over one decision (``actuation.lag_compensated_command``);
    with ``compensate_dead_time`` the MPC starts from the state predicted at the end of the
    dead time from the commands already issued (``actuation.DeadTimePredictor``).
    """

    model: str = spec("first_order", choices=("none", "first_order", "identified"))
    tau_s: float = spec(0.5, lo=0.0, hi=5.0, doc="time constant of the lag [s]; 0 = no lag")
    dead_time_s: float = spec(0.0, lo=0.0, hi=1.0, doc="pure delay before the lag [s]")
    compensate_dead_time: bool = spec(True, doc="predict the initial state over the dead time")


@dataclass(frozen=True)
class SpeedShapingConfig:
    """One speed-shaping MPC agent (multiple slack, constant slack or no penalty)."""

    name: str = spec("speed-shaping-mpc", doc="agent name (results and tables)")
    mpc: MPCConfig = MPCConfig()
    reference: ReferenceConfig = ReferenceConfig()
    actuator: ActuatorModelConfig = field(default_factory=ActuatorModelConfig)
    sysid: SysIdConfig = field(default_factory=SysIdConfig)
    actuator_tau_s: float | None = spec(
        None, lo=0.0, hi=5.0, doc="older form of actuator.tau_s (wins when set; 0 = model none)"
    )
    fallback_max_age_steps: int = spec(
        10, lo=0, hi=1000, doc="a previous plan older than this many decisions is not reused"
    )
    lane_keeping: bool = spec(True, doc="steer to the current lane centre when the action has steering")
    standstill_speed_mps: float = spec(
        0.5, lo=0.0, hi=5.0, doc="below this speed the distance limit admits the unavoidable creep (not in the paper)"
    )
    safety: SafetyConfig = field(default_factory=SafetyConfig)

    @property
    def actuator_model(self) -> ActuatorModelConfig:
        """``actuator`` with the older ``actuator_tau_s`` applied (0 or model none: no lag)."""
        a = self.actuator
        tau = a.tau_s if self.actuator_tau_s is None else self.actuator_tau_s
        model = "none" if tau <= 0.0 else a.model
        return ActuatorModelConfig(model, tau, a.dead_time_s, a.compensate_dead_time)


@dataclass(frozen=True)
class PDConfig:
    """The PD baseline, eq. (17): jerk from the acceleration error to the combined target."""

    name: str = spec("pd", doc="agent name")
    k_p: float = spec(4.0, lo=0.0, doc="proportional gain K_P [1/s]")
    k_d: float = spec(0.1, lo=0.0, doc="derivative gain K_D [-]")
    horizon_s: float = spec(7.0, lo=0.5, hi=30.0, doc="length of the reference computed every step")
    n_steps: int = spec(30, lo=2, hi=400, doc="reference grid points (same grid as the MPC)")
    reference: ReferenceConfig = ReferenceConfig()
    actuator_tau_s: float = spec(0.5, lo=0.0, hi=5.0, doc="actuator time constant to compensate; 0 disables")
    lane_keeping: bool = spec(True, doc="steer to the current lane centre when the action has steering")
    a_s_min_mps2: float = spec(
        MPCConfig.a_s_min_mps2, lo=-10.0, hi=0.0,
        doc="comfortable deceleration of the reference's speed envelope (the MPC's comfort band (12))",
    )
    u_s_min_mps3: float = spec(
        MPCConfig.u_s_min_mps3, lo=-100.0, hi=0.0,
        doc="comfortable jerk of the reference's speed envelope (the MPC's comfort band (13))",
    )

