"""Figures of a results directory: one per scenario and plotted seed, every agent in it.

``figures/<scenario>_seed<k>.png`` (the speed-shaping paper's Fig. 9-10 style, one colour per
agent):

* running distance of the front bumper with each agent's own scene lines, in its colour: the
  red stop line (dashed) and the leader's rear minus the agent's distance margin (dotted: the
  speed-shaping agents' ``reference.d_bar_gap_m``, 5 m by default, from the run's resolved agent
  config; the rear itself for agents without one), both from that agent's trace (they differ
  between agents once a cut-in depends on the ego's motion, and each ends where its episode
  ended);
* speed; acceleration with the comfort band and the hard limits; jerk with its band, the axis
  scaled to the data (the 99.5th percentile of |jerk| over all agents, at least 1.5 x the band)
  and every peak beyond it annotated with its value;
* a lateral panel (ego y with lane boundaries, lane 0 on top as in the videos) whenever any
  agent changes lane;
* a collision marker (red X) where an episode ended in a collision.

``figures/<scenario>_seed<k>_xy.png``: the top-down x-y path of every agent with the lanes, for
the same lateral scenarios, dots every second.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluation.results import ResultsDir, safe_name
from av_mpc_env.config import to_dict
from av_mpc_env.env_config import MetricsConfig, RoadConfig
from av_mpc_env.vehicles import LaggedVehicle

#: the ego's half length [m]: the scenarios build the ego as a LaggedVehicle (highway-env's car)
EGO_HALF_LENGTH_M = LaggedVehicle.LENGTH / 2.0
JERK_PERCENTILE = 99.5

Trace = dict[str, np.ndarray]


@dataclass(frozen=True)
class Scene:
    """What the figures need from a scenario's resolved config (``DIR/config/scenario-<s>.yaml``;
    a key it lacks takes the env's default) and from the agents' (``DIR/config/agent-<a>.yaml``)."""

    lanes: int
    lane_width_m: float
    bands: dict[str, Any]
    #: per agent label, how far behind the leader's rear bumper its dotted line is drawn [m]
    leader_margins_m: dict[str, float] = field(default_factory=dict)

    @classmethod
    def of(cls, res: ResultsDir, scenario: str, agents: tuple[str, ...] = ()) -> Scene:
        cfg = res.saved_config(f"scenario-{scenario}")
        road = {**to_dict(RoadConfig()), **cfg.get("road", {})}
        bands = {**to_dict(MetricsConfig()), **cfg.get("metrics", {})}
        margins = {a: _leader_margin_m(res.saved_config(f"agent-{a}")) for a in agents}
        return cls(int(road["lanes"]), float(road["lane_width_m"]), bands, margins)

    def lane_of(self, y_m: np.ndarray) -> np.ndarray:
        return np.clip(np.round(y_m / self.lane_width_m), 0, self.lanes - 1).astype(int)

    def boundaries_m(self) -> np.ndarray:
        return (np.arange(self.lanes + 1) - 0.5) * self.lane_width_m


def _leader_margin_m(agent_config: dict[str, Any]) -> float:
    """The speed-shaping distance limit behind the leader (``reference.d_bar_gap_m``), else 0."""
    reference = agent_config.get("reference")
    return float(reference.get("d_bar_gap_m", 0.0)) if isinstance(reference, dict) else 0.0


def changes_lane(traces: dict[str, Trace], scene: Scene) -> bool:
    """True when any agent's ego ends a sample in another lane than it started in."""
    return any(np.any(scene.lane_of(tr["y_m"]) != scene.lane_of(tr["y_m"][:1])) for tr in traces.values())


def jerk_limit(traces: dict[str, Trace], band: tuple[float, float]) -> float:
    """Half-height of the jerk axis [m/s^3]: a high percentile of |jerk|, at least 1.5 x the band."""
    values = np.concatenate([np.abs(tr["jerk_mps3"]) for tr in traces.values()])
    values = values[np.isfinite(values)]
    floor = 1.5 * max(abs(band[0]), abs(band[1]))
    return float(max(np.percentile(values, JERK_PERCENTILE) * 1.1, floor)) if values.size else floor


def make_figures(res: ResultsDir, experiment: dict[str, Any], summary: dict[str, Any], draw: bool = True) -> list[Path]:
    """Write every figure; returns their paths (for report.md): per scenario, sweep cell (one
    figure set per cell of a sweep, named after it) and plotted seed.

    :param draw: False (``--no-figures``) draws nothing and returns the figures a drawing
        report would write that ``figures/`` already has, so report.md keeps linking them.
    """
    if draw:
        import matplotlib  # noqa: PLC0415 - matplotlib loads only when figures are drawn, Agg first

        matplotlib.use("Agg")
    seeds = experiment.get("trace_seeds") or [experiment["seed"]]
    rows = res.rows_by_key()
    crashed = {key for key, row in rows.items() if row.get("collision", 0) > 0}
    files = []
    for scenario, by_agent in summary.items():
        scene = Scene.of(res, scenario, tuple(by_agent))
        for cell in dict.fromkeys(key[3] for key in rows if key[0] == scenario):
            for seed in seeds:
                files += _episode_figures(res, scene, (scenario, cell, seed), tuple(by_agent), rows, crashed, draw)
    return files


def _episode_figures(res: ResultsDir, scene: Scene, episode: tuple[str, str, int], agents: tuple[str, ...],
                     rows: dict[tuple[str, str, int, str], Any], crashed: set[tuple[str, str, int, str]],
                     draw: bool) -> list[Path]:
    """The time-series figure (and the top-down path of a lateral scenario) of one scenario,
    sweep cell (``""``: none) and seed, every agent that kept its trace in one figure."""
    scenario, cell, seed = episode
    read = {a: res.read_trace(scenario, a, seed, cell) for a in agents}
    traces = {a: t for a, t in read.items() if t is not None and len(t["t_s"])}
    if not traces:
        return []
    name = f"{scenario}_{safe_name(cell)}_seed{seed}" if cell else f"{scenario}_seed{seed}"
    lost = [a for a, t in read.items() if t is None and (scenario, a, seed, cell) in rows]
    if lost and draw:  # a trace deleted (or damaged) after its episode ran: say who is missing
        print(f"warning: figures/{name}.png leaves out {', '.join(lost)}: their episode "
              f"ran but its trace under {res.path / 'traces'} is missing or damaged", file=sys.stderr)
    collided = {a for a in traces if (scenario, a, seed, cell) in crashed}
    lateral = changes_lane(traces, scene)
    out = res.path / "figures" / f"{name}.png"
    title = f"{scenario}, {cell.replace(';', ', ')}, seed {seed}" if cell else f"{scenario}, seed {seed}"
    files = drawn_or_kept(out, partial(time_figure, traces, scene, collided, lateral, title), draw)
    if lateral:
        out_xy = out.with_name(f"{name}_xy.png")
        files += drawn_or_kept(out_xy, partial(xy_figure, traces, scene, collided, f"{title}: top-down path"), draw)
    return files


def drawn_or_kept(out: Path, make: Callable[[], Any], draw: bool, dpi: int = 110) -> list[Path]:
    """``[out]`` after saving the figure ``make()`` there; without ``draw``, ``[out]`` if a
    figure was drawn there before, else ``[]``: ``--no-figures`` means "do not (re)draw", not
    "forget the figures" (one place decides which figures a report links, drawn or not).

    A figure that fails to draw costs only that figure: the report (tables, summary.json,
    the other figures) is what a run is for, and it is written after the episodes. The
    failure is a warning naming the figure and the error; an older file of that name is
    removed (it no longer matches the rows, and ``--no-figures`` would link it) and ``[]``
    returned.
    """
    if not draw:
        return [out] if out.is_file() else []
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib loads only when figures are drawn

    before = set(plt.get_fignums())
    try:
        return [save_figure(make(), out, dpi)]
    except Exception as exc:  # noqa: BLE001 - any drawing bug: warn, keep the report
        for num in set(plt.get_fignums()) - before:  # what make() had opened when it failed
            plt.close(num)
        out.unlink(missing_ok=True)
        print(f"warning: {out.parent.name}/{out.name} not drawn ({type(exc).__name__}: {exc}); the report is "
              "written without it", file=sys.stderr)
        return []


def save_figure(fig: Any, out: Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``out`` (creating its folder), close it and return ``out``."""
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib loads only when figures are drawn

    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def time_figure(traces: dict[str, Trace], scene: Scene, collided: set[str], lateral: bool, title: str) -> Any:
    """The time-series figure: x, v, a, jerk (and y when ``lateral``), one colour per agent."""
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib loads only when figures are drawn

    n = 5 if lateral else 4
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.25 * n), sharex=True)
    colors = _colors(traces)
    for name, tr in traces.items():
        c = colors[name]
        front = tr["x_m"] + EGO_HALF_LENGTH_M
        axes[0].plot(tr["t_s"], front, color=c, label=name)
        _scene_lines(axes[0], tr, c, scene.leader_margins_m.get(name, 0.0))
        axes[1].plot(tr["t_s"], tr["speed_mps"], color=c)
        axes[2].plot(tr["t_s"], tr["accel_mps2"], color=c)
        axes[3].plot(tr["t_s"], tr["jerk_mps3"], color=c, lw=0.8)
        if lateral:
            axes[4].plot(tr["t_s"], tr["y_m"], color=c)
        if name in collided:
            values = [front, tr["speed_mps"], tr["accel_mps2"], tr["jerk_mps3"]] + ([tr["y_m"]] if lateral else [])
            for ax, v in zip(axes, values):
                ax.plot(tr["t_s"][-1], v[-1], "X", color="red", ms=9, mec="k", zorder=5)
    _bands(axes[2], axes[3], scene.bands)
    _jerk_axis(axes[3], traces, colors, scene.bands["comfort_jerk_mps3"])
    if lateral:
        _lanes(axes[4], scene, horizontal=True)
        axes[4].set_ylabel("lateral y [m]")
    axes[0].set_ylabel("front bumper x [m]")
    axes[1].set_ylabel("speed [m/s]")
    axes[2].set_ylabel("accel [m/s²]")
    axes[3].set_ylabel("jerk [m/s³]")
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(title)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(handles=_legend(axes[0], collided, scene, tuple(traces)), fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def xy_figure(traces: dict[str, Trace], scene: Scene, collided: set[str], title: str) -> Any:
    """Top-down path (x along the road, y across it, lane 0 on top) of every agent."""
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib loads only when figures are drawn

    fig, ax = plt.subplots(figsize=(10, 1.2 + 0.9 * scene.lanes))
    colors = _colors(traces)
    for name, tr in traces.items():
        ax.plot(tr["x_m"], tr["y_m"], color=colors[name], label=name)
        dt = float(np.median(np.diff(tr["t_s"]))) if len(tr["t_s"]) > 1 else 1.0
        every = max(int(round(1.0 / dt)), 1)
        ax.plot(tr["x_m"][::every], tr["y_m"][::every], ".", color=colors[name], ms=4)
        if name in collided:
            ax.plot(tr["x_m"][-1], tr["y_m"][-1], "X", color="red", ms=10, mec="k", zorder=5, label=f"{name}: collision")
    _lanes(ax, scene, horizontal=True)
    ax.set_xlabel("x [m] (dots every 1 s)")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def _colors(traces: dict[str, Trace]) -> dict[str, Any]:
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib loads only when figures are drawn

    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {name: cycle[i % len(cycle)] for i, name in enumerate(traces)}


def _scene_lines(ax: Any, tr: Trace, color: Any, margin_m: float) -> None:
    """This agent's red stop line and leader rear - ``margin_m``, from its own trace."""
    stop = tr["stop_line_x_m"]
    if np.any(np.isfinite(stop)):
        ax.plot(tr["t_s"], stop, "--", color=color, lw=1, alpha=0.8)
    leader = tr["x_m"] + EGO_HALF_LENGTH_M + tr["front_gap_m"] - margin_m
    if np.any(np.isfinite(leader)):
        ax.plot(tr["t_s"], leader, ":", color=color, lw=1.2)


def _legend(ax: Any, collided: set[str], scene: Scene, agents: tuple[str, ...]) -> list[Any]:
    from matplotlib.lines import Line2D  # noqa: PLC0415 - matplotlib loads only when figures are drawn

    margins = sorted({scene.leader_margins_m.get(a, 0.0) for a in agents})
    gap = f"{margins[0]:g} m" if len(margins) == 1 else "its gap (" + ", ".join(f"{m:g}" for m in margins) + " m)"
    leader = "leader rear" if margins == [0.0] else f"leader rear - {gap}"
    handles, _ = ax.get_legend_handles_labels()
    handles += [Line2D([], [], ls="--", color="grey", label="red stop line (per agent)"),
                Line2D([], [], ls=":", color="grey", label=f"{leader} (per agent)")]
    if collided:
        handles.append(Line2D([], [], ls="", marker="X", color="red", mec="k", label="collision"))
    return handles


def _bands(ax_a: Any, ax_j: Any, bands: dict[str, Any]) -> None:
    for ax, key in ((ax_a, "comfort_accel_mps2"), (ax_j, "comfort_jerk_mps3")):
        lo, hi = bands[key]
        ax.axhspan(lo, hi, color="green", alpha=0.08)
    for y in bands["hard_accel_mps2"]:
        ax_a.axhline(y, color="k", ls="--", lw=0.8)


def _jerk_axis(ax: Any, traces: dict[str, Trace], colors: dict[str, Any], band: tuple[float, float]) -> None:
    """Scale the jerk axis to the data and annotate each agent's peak beyond it.

    The labels are stacked in the axis' left corner on the peak's side (top for positive
    peaks, bottom for negative), in time order, each with an arrow to its clipped peak: placed
    at the peaks they overlapped when two agents peaked close in time.
    """
    lim = jerk_limit(traces, band)
    ax.set_ylim(-lim, lim)
    peaks = []
    for name, tr in traces.items():
        j = np.where(np.isfinite(tr["jerk_mps3"]), tr["jerk_mps3"], 0.0)
        i = int(np.argmax(np.abs(j)))
        if abs(j[i]) > lim:
            peaks.append((float(tr["t_s"][i]), float(j[i]), name))
    for side in (1.0, -1.0):
        stack = sorted(p for p in peaks if np.sign(p[1]) == side)
        for k, (t_s, jerk, name) in enumerate(stack):
            ax.annotate(f"{name}: peak {jerk:.3g} m/s³ at {t_s:.2f} s (clipped)", (t_s, 0.97 * lim * side),
                        xytext=(0.01, 0.5 + side * (0.45 - 0.13 * k)), textcoords="axes fraction", fontsize=6.5,
                        color=colors[name], ha="left", va="top" if side > 0 else "bottom",
                        arrowprops={"arrowstyle": "->", "color": colors[name], "lw": 0.7},
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": colors[name], "alpha": 0.8})


def _lanes(ax: Any, scene: Scene, horizontal: bool) -> None:
    """Lane boundaries (solid at the road edges, dashed between lanes); lane 0 on top."""
    b = scene.boundaries_m()
    for i, y in enumerate(b):
        edge = i in (0, len(b) - 1)
        ax.axhline(y, color="k" if edge else "grey", lw=1.0 if edge else 0.7, ls="-" if edge else "--")
    ax.set_ylim(b[-1] + 0.5, b[0] - 0.5)  # inverted: y grows downwards, as highway-env draws it
    ax.set_yticks(np.arange(scene.lanes) * scene.lane_width_m,
                  [f"lane {i}" for i in range(scene.lanes)], fontsize=7)
