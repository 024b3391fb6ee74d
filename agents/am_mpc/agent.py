"""AM-MPC agents on the av_mpc_env ``scene`` observation.

Registered agents (``agents/__init__.py``):

* ``am-mpc`` — Algorithm 1 with the identified first-order actuator model (the paper's
  proposal, eq. 3);
* ``am-mpc-no-actuator`` — Algorithm 1 with no actuator model, v[i+1] = v_c[i] (the
  paper's conventional baseline, eq. 2, piecewise-constant acceleration);
* ``joint-mpc`` — the joint SCP baseline (:mod:`agents.am_mpc.joint`) with the same model
  as ``am-mpc``.

Per decision step (:meth:`AMAgent.act`) [ours where the paper is silent]:

1. the scene gives the ego state (x, y, heading, steering, speed, realised acceleration,
   yaw rate); the model's theta is the direction of *motion* (course), i.e. the heading plus
   the bicycle's slip angle beta = atan(tan(steering) / 2): the model moves its positions
   along theta, while highway-env's car moves along heading + beta (at 25 m/s and a yaw rate
   of 0.4 rad/s using the bare heading under-predicts the lateral speed by about 1 m/s);
   the lanes (the admissible corridor: the lanes the task involves, see :meth:`corridor`), the task
   (``target_lane``, ``return_lane``, ``desired_speed_mps``) and the other vehicles;
2. obstacles: the ``max_count`` nearest present vehicles within ``range_m`` (centre
   distance), predicted from their observed speed and realised acceleration, the acceleration
   held until they stop (``obstacles.prediction: constant_acceleration``, the default; or
   ``constant_velocity``), each an
   ellipse with semi-axes A = sqrt(2) (L_ego + L_j) / 2 + margin_long + headway v_follower
   and B = sqrt(2) (W_ego + W_j) / 2 + margin_lat (sqrt(2): the smallest axis-aligned ellipse
   of that aspect ratio containing the Minkowski sum of the two rectangles; the follower is the
   ego for a vehicle ahead, the vehicle itself for one behind);
3. a red stop line ahead is a bound on x (an imaginary obstacle, like the road edges);
4. the MPC plans (warm start / fallbacks, :class:`~agents.am_mpc.mpc.RecedingHorizonMPC`);
   when it has no plan but the braking fallback (solver failure and no usable shifted plan)
   or raises, the shared emergency brake (:mod:`agents.safety`) acts instead: the action
   space's minimum, lane kept, counted as ``emergency_brakes`` and not as a fallback
   (``safety.emergency_brake: false``: the braking plan within the limits, a fallback);
5. the action: longitudinal = v_c[0] in velocity mode; in acceleration mode the planned
   acceleration of the first step (v[1] - v[0]) / dt; steering = the bicycle-model inversion
   :func:`agents.lateral.steering_for_yaw_rate` of the planned yaw rate theta_d[1] at the
   measured speed.

Actuator identification (``actuator.model: identified``): at the first :meth:`reset` the agent
builds a copy of the env — id from ``sysid.env_id`` or ``info["env_id"]``, overrides from
``sysid.env_config`` or ``info["env_config"]`` — and fits tau and the dead time to a step
response (:mod:`agents.am_mpc.sysid`), again whenever the env id or overrides change. Without an
env id, or when the identification fails (a RuntimeWarning says why, once per env), it uses
``actuator.tau_s`` and ``dead_time_s`` - not a lag identified on an earlier env - and reports
``actuator_identified`` False in :meth:`stats`; :meth:`identify` can also be called explicitly.

Decision period: the env's (``info["dt_s"]``, 1 / ``policy_frequency``) must be a whole number
of model steps ``dt_s`` (a ValueError at :meth:`reset` otherwise: a 0.04 s decision was planned
as one 0.1 s step); over a decision of k steps the plan is shifted by k and the dead-time
history holds the issued command k times.
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np

from agents.am_mpc.config import AMConfig, ObstacleConfig, load_am_config
from agents.am_mpc.model import Instance, MotionModel, Obstacles, Plan
from agents.am_mpc.mpc import RecedingHorizonMPC
from agents.am_mpc.sysid import ActuatorFit, identify_actuator
from agents.base import AgentStats, action_scale_for
from agents.lateral import steering_for_yaw_rate
from agents.safety import EmergencyBrake
from av_mpc_env.action_scale import ActionScale
from av_mpc_env.config import nearest_steps
from av_mpc_env.scene import VEH, SceneView, require_scene_space


class AMAgent:
    """A receding-horizon AM (or joint) MPC acting through the common action space."""

    observation = "scene"

    def __init__(self, config: AMConfig) -> None:
        self.config = config
        self.name = config.name
        self.fit: ActuatorFit | None = None
        self._identified_for: tuple[str | None, str] | None = None
        self.model = MotionModel(config)
        self.mpc: RecedingHorizonMPC | None = None
        self.scale: ActionScale | None = None
        self.decision_steps = 1
        self.qp_solves: list[int] = []
        self.sources: dict[str, int] = {}
        self._issued: deque[float] = deque(maxlen=max(1, self.model.delay_steps))
        self._last_planned = math.nan
        self._reached_target = False
        self._start_lane: int | None = None  # the lane of the first decision step (corridor)
        self.last_plan: Plan | None = None
        self.last_instance: Instance | None = None
        self.emergency = EmergencyBrake(config.safety)

    # ------------------------------------------------------------------ set-up
    def identify(self, env_id: str, env_config: dict[str, Any] | None = None) -> ActuatorFit:
        """Identify the actuator on a copy of ``env_id`` and rebuild the model with it."""
        fit = identify_actuator(env_id, env_config, self.config.sysid, self.config.sysid.seed)
        self.fit = fit
        self.model = self.model.with_actuator(fit.tau_s, fit.dead_time_s)
        self.mpc = None  # the layers depend on alpha and the delay: rebuild once
        return fit

    def _use_configured_actuator(self) -> None:
        """Back to the configured ``tau_s`` and dead time (not a lag identified on another env)."""
        if self.fit is not None:
            self.fit = None
            self.model = MotionModel(self.config)
            self.mpc = None  # rebuilt at this reset (the layers are cached per model)

    def _decision_steps(self, dt_s: float) -> int:
        """Model steps per decision of an env deciding every ``dt_s``; a ValueError unless that is
        a whole number (the plan is shifted and the dead-time commands are held in model steps)."""
        k = nearest_steps(dt_s, self.config.dt_s)
        if k < 1 or abs(dt_s - k * self.config.dt_s) > 1e-9 * max(dt_s, 1.0):
            raise ValueError(
                f"{self.name}: the env decides every {dt_s:g} s (policy_frequency), not a whole number of the "
                f"model's dt_s {self.config.dt_s:g} s steps; set the agent's dt_s to {dt_s:g} s or a whole "
                f"fraction of it, or the env's policy_frequency to {1.0 / self.config.dt_s:g} Hz divided by a whole "
                "number"
            )
        return k

    def reset(self, observation_space: gym.Space, action_space: gym.Space, info: dict) -> None:
        require_scene_space(observation_space, self.name)
        self.scale = action_scale_for(action_space, info)
        self.decision_steps = self._decision_steps(float(info.get("dt_s", self.config.dt_s)))
        if self.config.actuator.model == "identified":
            env_id = self.config.sysid.env_id or info.get("env_id")
            env_config = self.config.sysid.env_config or info.get("env_config")
            key = (env_id, repr(env_config))
            # identify once per env (id + config); a new env (e.g. another tau) is re-identified
            if env_id and key != self._identified_for:
                self._identified_for = key  # a failure is not retried at every reset
                try:
                    self.identify(env_id, env_config)
                except Exception as exc:  # noqa: BLE001 - best effort: the configured lag, said once
                    self._use_configured_actuator()
                    warnings.warn(f"{self.name}: actuator identification on {env_id} failed "
                                  f"({type(exc).__name__}: {exc}); planning with the configured tau_s "
                                  f"{self.config.actuator.tau_s:g} s", RuntimeWarning, stacklevel=2)
        if self.mpc is None:
            self.mpc = RecedingHorizonMPC(self.model)
            # Warm-up solve: Clarabel's first solve allocates and factorizes symbolically
            # (~0.1 s); do it here, not in the first decision step.
            self.mpc.solver.solve(*_warm_up_problem(self.model))
        self.mpc.reset()
        self.qp_solves = []
        self._issued = deque(maxlen=max(1, self.model.delay_steps))
        self._last_planned = math.nan  # v_c[0] of the last plan followed (NaN: none or emergency)
        self._reached_target = False
        self._start_lane = None
        self.last_plan = None
        self.emergency.reset()

    # ------------------------------------------------------------------ acting
    def act(self, obs: Any) -> np.ndarray:
        """Plan and return the first command, float32 in the action space."""
        if self.mpc is None or self.scale is None:
            raise RuntimeError("call reset() before act()")
        view = SceneView(obs)
        try:
            self.observe(view)
            inst = self.instance(view)
            self.last_instance = inst  # what was solved (benchmarks record it)
            plan, source = self.mpc.plan(inst, self.decision_steps, accept=lambda p: self.on_road(view, p))
        except Exception as exc:  # noqa: BLE001 - never raise inside an episode: brake instead
            inst, plan, source = None, None, f"fallback_error:{type(exc).__name__}"
            self.mpc.counts["fallbacks_braking"] += 1
        if self.emergency.enabled and (plan is None or source == "fallback_braking"):
            action, plan, source = self._emergency_action(view), None, "emergency_brake"
        else:
            action = self._action(view, plan)
        self.sources[source] = self.sources.get(source, 0) + 1
        self.last_plan = plan
        if self.mpc.last_info is not None:
            self.qp_solves.append(self.mpc.last_info.qp_solves)
        return action

    def _emergency_action(self, view: SceneView) -> np.ndarray:
        """The shared emergency brake; the issued command is remembered for the dead time."""
        assert self.scale is not None, "act() checks reset() was called"
        lon = EmergencyBrake.longitudinal(self.scale)
        self._remember(lon if self.scale.mode == "velocity" else max(0.0, view.ego("speed_mps") + lon * self.model.dt))
        self._last_planned = math.nan  # the command step is not charged for leaving an emergency
        return self.emergency.action(view, self.scale)

    def _remember(self, command_mps: float) -> None:
        """The speed command issued now, once per model step it is held (the dead-time
        history of the next instances is in model steps)."""
        self._issued.extend([command_mps] * self.decision_steps)

    def _action(self, view: SceneView, plan: Plan | None) -> np.ndarray:
        scale, lim, dt = self.scale, self.model.limits, self.model.dt
        assert scale is not None, "act() checks reset() was called"
        v_now = view.ego("speed_mps")
        if plan is None:  # last resort: brake within limits, wheels straight
            lon = max(0.0, v_now + 0.5 * lim.a_min_mps2 * dt) if scale.mode == "velocity" else 0.5 * lim.a_min_mps2
            return scale.to_action(lon, 0.0) if scale.lateral else scale.to_action(lon)
        if scale.mode == "velocity":
            lon = float(plan.v_c[0])
        else:
            lon = float(np.clip((plan.v[1] - plan.v[0]) / dt, lim.a_min_mps2, lim.a_max_mps2))
        self._remember(float(plan.v_c[0]))
        self._last_planned = float(plan.v_c[0])
        if not scale.lateral:
            return scale.to_action(lon)
        steer = steering_for_yaw_rate(float(plan.theta_d[1]), v_now, view.ego("length_m"), scale.max_steering_rad)
        return scale.to_action(lon, steer)

    # ------------------------------------------------------------------ scene -> instance
    def target_lane(self, view: SceneView) -> int:
        """task.target_lane, then task.return_lane once the return lane is clear (overtake):
        after the ego has reached the target lane, no vehicle of the return lane may come
        within [-clear_behind, +clear_ahead] of it over the horizon (constant speeds)."""
        target = int(round(view.task("target_lane")))
        ret = int(round(view.task("return_lane")))
        if ret < 0 or ret == target or not self._reached_target:
            return target
        t = self.config.task
        in_lane = np.round(view.vehicles("lane")).astype(int) == ret
        if not np.any(in_lane):
            return ret
        # Relative positions over the horizon at constant speeds: the return lane must stay
        # clear for the whole horizon (a slow leader 40 m ahead is caught within it).
        horizon = np.arange(self.model.N + 1) * self.model.dt
        dx0 = view.vehicles("x_m")[in_lane] - view.ego("x_m")
        dv = view.vehicles("speed_mps")[in_lane] - view.ego("speed_mps")
        dx = dx0[:, None] + dv[:, None] * horizon[None, :]
        blocked = np.any((dx > -t.return_clear_behind_m) & (dx < t.return_clear_ahead_m))
        return target if blocked else ret

    def observe(self, view: SceneView) -> None:
        """Update the episode state later decisions depend on, once per decision step and before
        the instance is built: the lane of the first decision step (``corridor``) and whether the
        ego has reached the target lane (``target_lane``: only then may it return)."""
        centres = view.lane("center_y_m")
        if self._start_lane is None:
            self._start_lane = _nearest_lane(view)
        target = int(round(view.task("target_lane")))
        if abs(view.ego("y_m") - centres[target]) < self.config.task.reached_tolerance_m:
            self._reached_target = True

    def instance(self, view: SceneView) -> Instance:
        """The MPC problem of this decision step (measured state, task, obstacles); call
        ``observe`` first (``act`` does)."""
        lim, N, dt = self.model.limits, self.model.N, self.model.dt
        v0 = float(np.clip(view.ego("speed_mps"), 0.0, lim.v_max_mps))
        # The plan starts from a state inside the bounds (a measured yaw rate slightly beyond
        # kappa v or the yaw-rate bound would make the first rows infeasible).
        rate_cap = min(lim.yaw_rate_max_radps, lim.curvature_max_1pm * v0)
        theta_d0 = float(np.clip(view.ego("yaw_rate_radps"), -rate_cap, rate_cap))
        centres = view.lane("center_y_m")
        lane = self.target_lane(view)
        y_min, y_max = self.corridor(view, lane)
        d = self.model.delay_steps
        past = np.array(list(self._issued)[-d:], float) if d > 0 and len(self._issued) >= d else np.full(d, v0)
        return Instance(
            x0=view.ego("x_m"),
            y0=view.ego("y_m"),
            theta0=view.ego("heading_rad") + math.atan(0.5 * math.tan(view.ego("steering_rad"))),
            theta_d0=theta_d0,
            v0=v0,
            a0=view.ego("accel_mps2"),
            y_target=float(centres[lane]),
            v_desired=float(min(view.task("desired_speed_mps"), lim.v_max_mps)),
            y_min=y_min,
            y_max=y_max,
            obstacles=self.obstacles(view, N, dt),
            past_commands=past,
            x_stop=self.stop_x(view),
            last_command=self._last_planned,
        )

    @staticmethod
    def on_road(view: SceneView, plan) -> bool:
        """Whether the planned ego centre stays between the outer road edges (the env's
        off-road test). The road bounds of the QP are soft: an infeasible instance can be
        "solved" by a plan that leaves the road, which is a failure (the fallbacks act)."""
        centres, widths = view.lane("center_y_m"), view.lane("width_m")
        y = np.asarray(plan.y[1:])
        return bool(np.all(y >= np.min(centres - widths / 2.0)) and np.all(y <= np.max(centres + widths / 2.0)))

    def corridor(self, view: SceneView, lane: int) -> tuple[float, float]:
        """Admissible range of the ego centre y [m]: the road edges (``task.corridor: road``)
        (default) or [ours, ``task_lanes``] only the lanes the task involves — the lane the ego
        started the episode in, its current lane, the target lane and the return lane — so that
        lane changes stay the task's decision and a braking leader is not overtaken through a
        lane nobody asked for. The start lane stays in the corridor after the ego has crossed into
        the target lane, so that a lane change can still be aborted (a faster car closing from
        behind in the target lane: without it the corridor shrank to the target lane and pinned
        the ego to its edge until it was rear-ended). Minus half the ego width and
        ``obstacles.road_margin_m``."""
        centres, widths = view.lane("center_y_m"), view.lane("width_m")
        if self.config.task.corridor == "road":
            used = np.arange(len(centres))
        else:
            n = len(centres)
            current = _nearest_lane(view)
            start = current if self._start_lane is None else self._start_lane
            involved = [start, current, lane, int(round(view.task("target_lane")))]
            ret = int(round(view.task("return_lane")))
            if ret >= 0:
                involved.append(ret)
            used = np.clip(np.array(involved), 0, n - 1)
            used = np.arange(used.min(), used.max() + 1)
        half_w = view.ego("width_m") / 2.0 + self.config.obstacles.road_margin_m
        return (float(np.min(centres[used] - widths[used] / 2.0)) + half_w,
                float(np.max(centres[used] + widths[used] / 2.0)) - half_w)

    def stop_x(self, view: SceneView) -> float:
        """Largest admissible ego-centre x: a red stop line ahead of the front bumper [ours],
        minus ``obstacles.stop_margin_m``; inf if none (or already crossed: never brake past it)."""
        if view.stop_line("present") < 0.5 or view.stop_line("red") < 0.5:
            return math.inf
        half = view.ego("length_m") / 2.0
        line = view.stop_line("x_m")
        if view.ego("x_m") + half > line:
            return math.inf
        return line - half - self.config.obstacles.stop_margin_m

    def obstacles(self, view: SceneView, N: int, dt: float) -> Obstacles:
        """The nearest vehicles in fixed slots, predicted over the horizon (see module doc)."""
        oc = self.config.obstacles
        M = oc.max_count
        out = Obstacles.empty(M, N)
        if M == 0:
            return out
        rows = view.obs["vehicles"]
        rows = rows[rows[:, VEH["presence"]] > 0.5]
        ex, ey = view.ego("x_m"), view.ego("y_m")
        dist = np.hypot(rows[:, VEH["x_m"]] - ex, rows[:, VEH["y_m"]] - ey)
        keep = np.argsort(dist)
        keep = keep[dist[keep] <= oc.range_m][:M]
        t = np.arange(N + 1) * dt
        x, y = out.x.copy(), out.y.copy()
        a, b, present = out.a.copy(), out.b.copy(), out.present.copy()
        ego_size_m = (view.ego("length_m"), view.ego("width_m"))
        e_v = view.ego("speed_mps")
        for slot, r in enumerate(rows[keep]):
            h, v = r[VEH["heading_rad"]], max(r[VEH["speed_mps"]], 0.0)
            if oc.prediction == "constant_acceleration":
                acc = r[VEH["accel_mps2"]]
                speed = np.maximum(v + acc * t, 0.0)
                dist_t = np.concatenate([[0.0], np.cumsum((speed[:-1] + speed[1:]) / 2.0 * dt)])
            else:
                dist_t = v * t
            x[slot] = r[VEH["x_m"]] + math.cos(h) * dist_t
            y[slot] = r[VEH["y_m"]] + math.sin(h) * dist_t
            ahead = r[VEH["x_m"]] >= ex
            follower_speed = e_v if ahead else v
            a[slot], b[slot] = obstacle_ellipse_axes(ego_size_m, (r[VEH["length_m"]], r[VEH["width_m"]]), follower_speed, oc)
            present[slot] = True
        return Obstacles(x, y, a, b, present)

    # ------------------------------------------------------------------ stats
    def stats(self) -> AgentStats:
        """The MPC's counters; the braking fallbacks the emergency brake replaced are its own."""
        c = self.mpc.counts if self.mpc is not None else {}
        emergency = self.emergency.count
        solves = c.get("solves", 0)
        return AgentStats(
            solves=solves,
            solver_failures=c.get("solver_failures", 0),
            solver_retries=c.get("solver_retries", 0),
            fallbacks_shifted_plan=c.get("fallbacks_shifted_plan", 0),
            fallbacks_braking=c.get("fallbacks_braking", 0) - emergency,
            emergency_brakes=emergency,
            early_stops_on_failure=c.get("early_stops_on_failure", 0),
            qp_backend_fallbacks=self.mpc.qp_backend_fallbacks() if self.mpc is not None else 0,
            lane_change_starts=c.get("lane_change_starts", 0),
            lane_change_taken=c.get("lane_change_taken", 0),
            iterations_mean=c.get("iterations", 0) / solves if solves else 0.0,
            qp_solves_mean=float(np.mean(self.qp_solves)) if self.qp_solves else 0.0,
            actuator_tau_s=float(self.model.tau_s) if self.model.actuator == "first_order" else 0.0,
            actuator_dead_time_s=float(self.model.delay_steps * self.model.dt),
            actuator_identified=self.fit is not None,
        )


def _nearest_lane(view: SceneView) -> int:
    """The lane whose centre line is nearest the ego centre (the lane the ego is in)."""
    return int(np.argmin(np.abs(view.lane("center_y_m") - view.ego("y_m"))))


def obstacle_ellipse_axes(
    ego_size_m: tuple[float, float], size_m: tuple[float, float], follower_speed_mps: float, oc: ObstacleConfig
) -> tuple[float, float]:
    """Semi-axes (A, B) [m] of the ellipse the ego centre must stay out of (module doc, step 2).

    ``ego_size_m`` and ``size_m``: (length, width) [m] of the ego and the other vehicle;
    ``follower_speed_mps``: the ego's speed for a vehicle ahead, the vehicle's for one behind.
    """
    a = math.sqrt(2.0) * (ego_size_m[0] + size_m[0]) / 2.0 + oc.margin_long_m + oc.headway_s * follower_speed_mps
    b = math.sqrt(2.0) * (ego_size_m[1] + size_m[1]) / 2.0 + oc.margin_lat_m
    return a, b


def _warm_up_problem(model: MotionModel) -> tuple[Instance, Plan]:
    """Free two-lane road (ego centre y in [-1, 5] m), 15 m/s wanting 20 m/s, no obstacles.

    Arbitrary but fixed numbers: the solver's state after this solve is part of every episode.
    """
    obstacles = Obstacles.empty(model.config.obstacles.max_count, model.N)
    inst = Instance(x0=0.0, y0=0.0, theta0=0.0, theta_d0=0.0, v0=15.0, a0=0.0, y_target=0.0, v_desired=20.0,
                    y_min=-1.0, y_max=5.0, obstacles=obstacles)
    return inst, model.lane_following_plan(inst)


def _make_am(config: dict[str, Any] | None, name: str, where: str) -> AMAgent:
    data = dict(config or {})
    data.setdefault("name", name)
    return AMAgent(load_am_config(data, where))


def make_am_mpc(config: dict[str, Any] | None = None) -> AMAgent:
    """``am-mpc``: AM with the identified first-order actuator model."""
    return _make_am(config, "am-mpc", "configs/agents/am-mpc.yaml")


def make_am_mpc_no_actuator(config: dict[str, Any] | None = None) -> AMAgent:
    """``am-mpc-no-actuator``: AM with actuator model none (v[i+1] = v_c[i])."""
    return _make_am(config, "am-mpc-no-actuator", "configs/agents/am-mpc-no-actuator.yaml")


def make_joint_mpc(config: dict[str, Any] | None = None) -> AMAgent:
    """``joint-mpc``: the joint SCP baseline (same model/costs/constraints as am-mpc)."""
    return _make_am(config, "joint-mpc", "configs/agents/joint-mpc.yaml")
