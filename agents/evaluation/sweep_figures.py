"""Tables and figures of a sweep (``av-mpc report DIR`` on a run with a ``sweep:`` section).

* ``sweep_summary.csv`` and the "Sweep cells" table of ``report.md`` - per scenario, agent and
  cell: episodes, collision rate, hard-band violations (episodes with at least one),
  accel_dev_rms and rms_jerk means, p5 of the minimum front gap.
* ``figures/sweep_<scenario>_<agent>.png`` - per agent, heatmaps of collision rate,
  accel_dev_rms, rms_jerk and p5 of min_front_gap_m over the scenario's first two swept keys
  (one key: a single row). Further swept keys get one figure per combination of their values
  (``sweep_<scenario>_<agent>_<key>_<value>.png``).
* ``figures/degradation_<scenario>[_<key>_<value>].png`` - when the true lag
  ``env.ego.actuator.tau_s`` is swept: the same four metrics against the mismatch ratio
  ``true tau / modelled tau``, one curve per agent, one figure per combination of values of
  the other swept keys (not the modelled tau), e.g.
  ``degradation_cut-in_env.ego.actuator.dead_time_s_0.2.png``.

In these names (and the figures' titles) a float value is in its shortest form (``%g``: 0.0
is ``0``, 1.0 is ``1``), unlike the time-series figures, which name a cell by its CSV text
(``..._dead_time_s_0.0_...``); characters other than letters, digits, ``.``, ``_`` and ``-``
become ``_`` (:func:`~agents.evaluation.results.safe_name`). Existing results folders link
their figures by these names, so they are kept.

The *modelled* tau of an agent is the lag its config assumes in the cell: its saved config
with the cell's swept agent keys of the lag model applied (``agent.actuator_tau_s``,
``agent[label].actuator.tau_s``, ``agent.actuator.model``), read by the agents' own rule
(``actuator_tau_s`` of the speed-shaping agents and PD wins over ``actuator.tau_s`` when set;
``actuator.model: none`` is no lag model), else - for agents without a lag model (IDM, RL,
``actuator.model: none``) - the
scenario's configured (nominal) tau, the lag their design or training saw. A modelled tau of
0 (``actuator_tau_s: 0``, the speed-shaping agents' "no lag inversion"), configured or swept,
is no lag model either: such cells are plotted against the nominal tau too (a ratio against 0
does not exist). An agent whose lag model is swept gets one curve per modelled value
(legend ``<agent>, modelled tau <value> s``): its cells are different designs that share
ratios (true and modelled tau both 0.5 or both 1.0 are ratio 1). Agents with
``actuator.model: identified`` fit the lag at reset; their ratio is against the nominal tau
they would otherwise assume, so a flat curve shows the identification removing the mismatch.

A figure that cannot be drawn is a warning naming it, not a failed report
(:func:`~agents.evaluation.figures.drawn_or_kept`).
"""

from __future__ import annotations

import csv
import io
import itertools
import math
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluation.figures import drawn_or_kept
from agents.evaluation.results import ResultsDir, safe_name, write_atomic
from agents.evaluation.sweep import COLUMN_PREFIX, SweepAxis, override_at, parse_axes
from av_mpc_env.config import deep_merge
from av_mpc_env.env_config import EgoConfig

TRUE_TAU = COLUMN_PREFIX + "env.ego.actuator.tau_s"
#: (metric id, label): the four quantities of every heatmap and degradation curve
FIGURE_METRICS: tuple[tuple[str, str], ...] = (
    ("collision_rate", "collision rate"),
    ("accel_dev_rms", "accel_dev_rms [m/s²]"),
    ("rms_jerk", "rms_jerk [m/s³]"),
    ("min_front_gap_p5", "min front gap p5 [m]"),
)


def sweep_columns_of(rows: list[dict[str, Any]], scenario: str) -> list[str]:
    """The sweep columns set in this scenario's rows, in CSV order."""
    cols = [k for k in rows[0] if k.startswith(COLUMN_PREFIX)] if rows else []
    return [c for c in cols if any(r[c] is not None for r in rows if r["scenario"] == scenario)]


def cell_stats(rows: list[dict[str, Any]]) -> dict[str, float]:
    """The summary of one cell's episodes (one agent, one scenario)."""
    gaps = np.array([r["min_front_gap_m"] for r in rows])
    return {
        "n": len(rows),
        "collision_rate": float(np.mean([r["collision"] for r in rows])),
        "hard_violation_rate": float(np.mean([r["hard_accel_violations"] > 0 for r in rows])),
        "accel_dev_rms": float(np.mean([r["accel_dev_rms"] for r in rows])),
        "rms_jerk": float(np.mean([r["rms_jerk"] for r in rows])),
        "min_front_gap_p5": float(np.percentile(gaps, 5)),
    }


def summarize_cells(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One dict per (scenario, agent, cell) in row order: the cell's values and :func:`cell_stats`."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        cols = sweep_columns_of(rows, r["scenario"])
        key = (r["scenario"], r["agent"], tuple((c, r[c]) for c in cols))
        groups.setdefault(key, []).append(r)
    return [{"scenario": s, "agent": a, **dict(cell), **cell_stats(rs)} for (s, a, cell), rs in groups.items()]


def _modelled_tau(res: ResultsDir, scenario: str, agent: str, cell: dict[str, Any]) -> float:
    """The lag ``agent`` assumes in ``cell`` (see the module doc); the scenario's nominal tau
    when it has no lag model, a modelled tau of 0 (no lag inversion) included."""
    tau = _lag_model_s(_cell_agent_config(res, agent, cell)[0])
    return tau if tau is not None else _nominal_tau(res, scenario)


def _nominal_tau(res: ResultsDir, scenario: str) -> float:
    """The scenario's configured lag [s], saved with the run."""
    scen = res.saved_config(f"scenario-{scenario}")
    return float(scen.get("ego", {}).get("actuator", {}).get("tau_s", EgoConfig().actuator.tau_s))


def _cell_agent_config(res: ResultsDir, agent: str, cell: dict[str, Any]) -> tuple[dict[str, Any], bool]:
    """``agent``'s saved config with the cell's swept agent keys of its lag model applied (as
    the runner applies them), and whether a swept key sets it."""
    cfg = res.saved_config(f"agent-{agent}")
    swept = False
    for col, value in cell.items():
        axis = _lag_model_axis(col)
        if axis is not None and value is not None and axis.agent_label in (None, agent):
            cfg = deep_merge(cfg, override_at(cfg, axis.path, value))
            swept = True
    return cfg, swept


def _lag_model_axis(column: str) -> SweepAxis | None:
    """The sweep axis of a CSV column if it sets an agent's lag model (``actuator_tau_s`` or
    anything under ``actuator``), else None."""
    if not column.startswith(COLUMN_PREFIX + "agent"):
        return None
    (axis,) = parse_axes({column[len(COLUMN_PREFIX):]: [None]})
    return axis if axis.path.split(".")[0] in ("actuator", "actuator_tau_s") else None


def _lag_model_s(cfg: dict[str, Any]) -> float | None:
    """The lag [s] an agent's config models, by the agents' own rule
    (``SpeedShapingConfig.actuator_model``, PD's ``actuator_tau_s``, the AM ``actuator``): the
    older ``actuator_tau_s`` wins over ``actuator.tau_s`` when set; None for no lag model
    (``actuator.model: none``, a tau of 0, or no such keys: IDM, RL)."""
    section = cfg.get("actuator")
    actuator: dict[str, Any] = section if isinstance(section, dict) else {}
    tau = cfg.get("actuator_tau_s")
    if tau is None:
        tau = actuator.get("tau_s")
    if actuator.get("model", "first_order") not in ("first_order", "identified"):
        return None
    if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not tau > 0:
        return None
    return float(tau)


def write_sweep_outputs(res: ResultsDir, rows: list[dict[str, Any]], figures: bool = True) -> tuple[list[str], list[Path]]:
    """``sweep_summary.csv``, the markdown lines of the cell table, and the figure files
    (``figures=False``: none drawn, those ``figures/`` already has are returned)."""
    cells = summarize_cells(rows)
    if not cells or not any(k.startswith(COLUMN_PREFIX) for k in cells[0]):
        return [], []
    keys = list(dict.fromkeys(k for c in cells for k in c))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=keys)
    writer.writeheader()
    writer.writerows(cells)
    write_atomic(res.path / "sweep_summary.csv", text.getvalue())  # the old file or the new, never torn
    md = ["## Sweep cells", "", "Per scenario, agent and cell (`sweep_summary.csv`); the tables above pool the cells.", ""]
    sweep_keys = [k for k in keys if k.startswith(COLUMN_PREFIX)]
    head = [k[len(COLUMN_PREFIX):] for k in sweep_keys]
    md += ["| scenario | agent | " + " | ".join(head) + " | n | collision rate | hard-band episodes | "
           "accel_dev_rms | rms_jerk | min front gap p5 m |", "|" + "---|" * (len(head) + 8)]
    for c in cells:
        vals = " | ".join("" if c.get(k) is None else f"{c[k]:g}" if isinstance(c[k], float) else str(c[k])
                          for k in sweep_keys)
        md.append(f"| {c['scenario']} | {c['agent']} | {vals} | {c['n']} | {c['collision_rate']:.3f} | "
                  f"{c['hard_violation_rate']:.3f} | {c['accel_dev_rms']:.4f} | {c['rms_jerk']:.3f} | "
                  f"{c['min_front_gap_p5']:.2f} |")
    md.append("")
    return md, _figures(res, cells, figures)


def _figures(res: ResultsDir, cells: list[dict[str, Any]], draw: bool) -> list[Path]:
    """The heatmaps and degradation curves, drawn or (``draw=False``) those already there."""
    if draw:
        import matplotlib  # noqa: PLC0415

        matplotlib.use("Agg")
    out_dir = res.path / "figures"
    files: list[Path] = []
    for scenario in dict.fromkeys(c["scenario"] for c in cells):
        mine = [c for c in cells if c["scenario"] == scenario]
        cols = [k for k in mine[0] if k.startswith(COLUMN_PREFIX) and any(c.get(k) is not None for c in mine)]
        if not cols:
            continue
        for agent in dict.fromkeys(c["agent"] for c in mine):
            files += _heatmaps(out_dir, scenario, agent, [c for c in mine if c["agent"] == agent], cols, draw)
        if TRUE_TAU in cols:
            files += _degradation(res, out_dir, scenario, mine, cols, draw)
    return files


def _values(cells: list[dict[str, Any]], col: str) -> list[Any]:
    return sorted({c[col] for c in cells}, key=lambda v: (isinstance(v, str), v))


def _label(col: str, value: Any) -> str:
    return f"{col[len(COLUMN_PREFIX):]}={value:g}" if isinstance(value, float) else f"{col[len(COLUMN_PREFIX):]}={value}"


def _groups(cells: list[dict[str, Any]], rest: list[str]):
    """Combinations of the values of the ``rest`` columns: (suffix, matching cells)."""
    for combo in itertools.product(*(_values(cells, c) for c in rest)):
        sel = [c for c in cells if all(c[k] == v for k, v in zip(rest, combo))]
        suffix = "".join("_" + safe_name(_label(k, v)) for k, v in zip(rest, combo))
        title = ", ".join(_label(k, v) for k, v in zip(rest, combo))
        if sel:
            yield suffix, title, sel


def _heatmaps(out_dir: Path, scenario: str, agent: str, cells: list[dict[str, Any]], cols: list[str],
              draw: bool) -> list[Path]:
    ycol = cols[0]
    xcol = cols[1] if len(cols) > 1 else None
    files = []
    for suffix, title, sel in _groups(cells, cols[2:]):
        out = out_dir / f"sweep_{safe_name(scenario)}_{safe_name(agent)}{suffix}.png"
        files += drawn_or_kept(out, partial(_heatmap_figure, scenario, agent, sel, ycol, xcol, title), draw, dpi=100)
    return files


def _heatmap_figure(scenario: str, agent: str, sel: list[dict[str, Any]], ycol: str, xcol: str | None,
                    title: str) -> Any:
    import matplotlib.pyplot as plt  # noqa: PLC0415

    ys = _values(sel, ycol)
    xs = _values(sel, xcol) if xcol else [None]
    fig, axes = plt.subplots(1, 4, figsize=(15, 0.5 * len(ys) + 2.2), squeeze=False)
    for ax, (metric, label) in zip(axes[0], FIGURE_METRICS):
        grid = np.full((len(ys), len(xs)), np.nan)
        for c in sel:
            grid[ys.index(c[ycol]), xs.index(c[xcol]) if xcol else 0] = c[metric]
        cmap = "viridis" if metric == "min_front_gap_p5" else "magma_r"
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap=cmap,
                       vmin=0.0 if metric == "collision_rate" else None, vmax=1.0 if metric == "collision_rate" else None)
        for (i, j), v in np.ndenumerate(grid):
            if math.isfinite(v):
                ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=7, color="grey")
        ax.set_xticks(range(len(xs)), [f"{x:g}" if isinstance(x, float) else str(x) for x in xs] if xcol else [""])
        ax.set_yticks(range(len(ys)), [f"{y:g}" if isinstance(y, float) else str(y) for y in ys])
        ax.set_xlabel(xcol[len(COLUMN_PREFIX):] if xcol else "")
        ax.set_ylabel(ycol[len(COLUMN_PREFIX):])
        ax.set_title(label, fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(f"{scenario} - {agent}" + (f" ({title})" if title else ""), fontsize=10)
    fig.tight_layout()
    return fig


def _degradation(res: ResultsDir, out_dir: Path, scenario: str, cells: list[dict[str, Any]],
                 cols: list[str], draw: bool) -> list[Path]:
    rest = [c for c in cols if c != TRUE_TAU and _lag_model_axis(c) is None]  # the lag model: curves, not figures
    files = []
    for suffix, title, sel in _groups(cells, rest):
        out = out_dir / f"degradation_{safe_name(scenario)}{suffix}.png"
        files += drawn_or_kept(out, partial(_degradation_figure, res, scenario, sel, title), draw, dpi=100)
    return files


def _degradation_figure(res: ResultsDir, scenario: str, sel: list[dict[str, Any]], title: str) -> Any:
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, axes = plt.subplots(1, 4, figsize=(15, 3.4))
    for name, pts in _curves(res, scenario, sel).items():
        pts_x = [p for p, _ in pts]
        for ax, (metric, label) in zip(axes, FIGURE_METRICS):
            ax.plot(pts_x, [c[metric] for _, c in pts], marker="o", ms=3, label=name)
            ax.set_title(label, fontsize=9)
    for ax in axes:
        ax.set_xlabel("true tau / modelled tau")
        ax.axvline(1.0, color="grey", lw=0.8, ls=":")
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.03, 1.03)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{scenario}: degradation with the lag mismatch" + (f" ({title})" if title else ""), fontsize=10)
    fig.tight_layout()
    return fig


def _curves(res: ResultsDir, scenario: str, sel: list[dict[str, Any]]) -> dict[str, list[tuple[float, dict[str, Any]]]]:
    """{legend label: [(mismatch ratio, cell), ...] sorted by the ratio}: one curve per agent,
    or per agent and modelled tau where that is swept (its cells are different designs, and
    they share ratios: true and modelled tau 0.5 and 1.0 are both 1)."""
    out: dict[str, list[tuple[float, dict[str, Any]]]] = {}
    for c in sel:
        if c[TRUE_TAU] is None:
            continue
        cfg, swept = _cell_agent_config(res, c["agent"], c)
        tau = _lag_model_s(cfg)
        name = c["agent"] if not swept else f"{c['agent']}, modelled tau {tau or 0.0:g} s" + (
            " (no lag model: vs the nominal)" if tau is None else "")
        modelled = tau if tau is not None else _nominal_tau(res, scenario)  # _modelled_tau, config read once
        out.setdefault(name, []).append((c[TRUE_TAU] / modelled, c))
    return {name: sorted(pts, key=lambda p: p[0]) for name, pts in out.items()}  # by the ratio only, not the cells
