"""Alternating-minimization MPC with actuator dynamics (Babu et al., ACC 2019; issue 4).

Modules:

* :mod:`~agents.am_mpc.config` — validated frozen-dataclass configs (YAML in configs/agents);
* :mod:`~agents.am_mpc.model` — heading chain, actuator model (none / first_order), positions,
  problem instance, the common objective J;
* :mod:`~agents.am_mpc.layers` — the angular-acceleration layer (linearized, trust region) and
  the velocity layer (CCP, no trust region), DPP CVXPY problems built once;
* :mod:`agents.qp` (shared with the speed-shaping MPC) — re-solving them as persistent
  parametric QPs (Clarabel, PIQP, or the condensed dense QP);
* :mod:`~agents.am_mpc.mpc` — Algorithm 1 and the receding-horizon wrapper (warm start,
  fallbacks);
* :mod:`~agents.am_mpc.joint` — the joint SCP baseline;
* :mod:`~agents.am_mpc.sysid` — step-response identification of tau and dead time;
* :mod:`~agents.am_mpc.agent` — the ``am-mpc``, ``am-mpc-no-actuator`` and ``joint-mpc``
  agents on the ``scene`` observation;

What is the paper and what is ours
----------------------------------
[paper]: controls v_c and theta_dd; AM with the angular layer first (linearized, trust region
on theta, slack on affine collision constraints, yaw-rate, angular-acceleration and curvature
bounds) and the velocity layer second (affine in v, DC structure, CCP, no trust region);
first-order actuator model identified from data vs. no actuator model; 10 Hz, N = 50 steps of
0.1 s; v_max 25 m/s, a in [-6, 4] m/s^2; 70 m perception; road edges as imaginary obstacles;
warm start from the previous solution; goal cost (8).

[ours] (the paper's text is partial; each choice is documented where it is made):
heading chain and discrete actuator form (docs/am_mpc.md); the "none" model as v[i+1] = v_c[i];
dead time through the already-issued commands; the common objective J and its weights, with
each layer minimizing J over its block; x_f of the goal cost from a speed ramp; ellipse axes
(sqrt(2) x half-sums + margins + headway); per-step slack shared by the obstacles; soft road
edges and a red stop line as one more imaginary obstacle; curvature with the predicted actual
speed, in the angular layer only, plus a projection of the yaw rate onto it between layers;
stopping rule: each layer's latest step changed J by less than epsilon (relative), the
joint SCP's own test (``iteration.convergence``; the paper's "or collision free" clause is an
option); one persistent QP per number of present obstacles (``obstacles.compact_rows``); the
lane-following first guess; the guess repair; the fallback order (shifted plan, then braking
at a_min / 2); the overtake return rule and the lateral corridor;
theta measured as the direction of motion (heading + slip angle); the joint baseline's
details (trust regions on both blocks, same J and tolerance);
identification on a copy of the env with a 0.5 m/s speed step.
"""
