"""Tables and figures from a results directory (``av-mpc report DIR`` rebuilds them).

* ``summary.json`` - per scenario and agent, for every metric: n, mean, the half-width of the
  95 % confidence interval of the mean (Student t with n - 1 degrees of freedom,
  t s / sqrt(n): it holds at small n, where 1.96 s / sqrt(n) is too narrow; 0 at n = 1,
  where no interval exists; tables print "n = 1"), 5th and 95th percentile, min, max; the collision rate with a
  Wilson 95 % interval. Under ``paired``: per scenario, every agent's per-seed difference
  to the reference agent (agent minus reference, on the seeds both ran: a paired comparison)
  for the :data:`PAIRED_METRICS`, with the mean, its t interval (null for a single pair) and n;
  for the collision flag Newcombe's interval of the difference of two paired rates
  (:func:`paired_rate_difference`: at any n, ``ci95`` null as it is not symmetric).
  Under ``training_seeds``: per scenario and group of agents (an RL agent's training seeds,
  ``training_seeds:`` in the experiment), :func:`training_seed_summary`.
* ``report.md`` - the comparison table (collision rate, min front gap mean and p5,
  accel_dev_rms, rms_jerk, mean speed, compute time per step, fallbacks, emergency brakes),
  the paired differences to the reference agent, the across-training-seed table of RL agents,
  and a table of the means of every metric.
* ``figures/`` - per scenario and plotted seed, every agent (:mod:`agents.evaluation.figures`):
  x / v / a / jerk (and y with the lanes when an agent changes lane), a top-down x-y path for
  lateral scenarios.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluation.figures import make_figures
from agents.evaluation.results import ResultsDir, write_atomic
from agents.evaluation.runner import EXTRA_COLUMNS, EpisodeTask, tasks_of
from agents.evaluation.sweep import row_cell_id
from agents.evaluation.sweep_figures import write_sweep_outputs
from agents.evaluation.video import video_links
from av_mpc_env.metrics import METRIC_NAMES

#: every metric and per-episode counter of episodes.csv but the episode length
SUMMARY_METRICS = (*METRIC_NAMES, *(c for c in EXTRA_COLUMNS if c != "decision_steps"))


#: Metrics whose per-seed differences to the reference agent the report shows.
PAIRED_METRICS = ("collision", "min_front_gap_m", "accel_dev_rms", "rms_jerk", "mean_speed_mps")
#: 0/1 metrics: their paired difference is one of two rates (:func:`paired_rate_difference`).
RATE_METRICS = ("collision",)


def t_quantile(n: int, level: float = 0.95) -> float:
    """The two-sided Student-t quantile t(0.5 + level / 2, n - 1) of a mean over n >= 2 values."""
    from scipy.stats import t  # noqa: PLC0415 (scipy comes with cvxpy; loaded when reporting)

    return float(t.ppf(0.5 + level / 2.0, n - 1))


def t_half_width(values: np.ndarray, level: float = 0.95) -> float:
    """Half-width of the Student-t confidence interval of the mean (0 for n < 2)."""
    n = values.size
    if n < 2:
        return 0.0
    return t_quantile(n, level) * float(values.std(ddof=1)) / math.sqrt(n)


def mean_interval(values: np.ndarray, bounds: tuple[float, float] | None = None) -> dict[str, Any]:
    """{mean, ci95, ci95_low, ci95_high} of ``values`` with the Student-t 95 % interval; the
    interval fields are None for a single value (no interval exists), the ends clipped to
    ``bounds`` if given (e.g. (0, 1) for a rate)."""
    mean = float(values.mean())
    if values.size < 2:
        return {"mean": mean, "ci95": None, "ci95_low": None, "ci95_high": None}
    h = t_half_width(values)
    lo, hi = mean - h, mean + h
    if bounds is not None:
        lo, hi = max(bounds[0], lo), min(bounds[1], hi)
    return {"mean": mean, "ci95": h, "ci95_low": float(lo), "ci95_high": float(hi)}


def describe(values: list[float]) -> dict[str, float]:
    x = np.asarray(values, dtype=float)
    n = x.size
    return {
        "n": n,
        "mean": float(x.mean()),
        "ci95": t_half_width(x),
        "p5": float(np.percentile(x, 5)),
        "p95": float(np.percentile(x, 95)),
        "min": float(x.min()),
        "max": float(x.max()),
    }


def wilson(successes: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """{scenario: {agent: {metric: describe(...)}, "collision_rate": ...}} in row order."""
    groups: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        groups.setdefault(r["scenario"], {}).setdefault(r["agent"], []).append(r)
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for scenario, by_agent in groups.items():
        out[scenario] = {}
        for agent, rs in by_agent.items():
            # a column missing from an older episodes.csv (e.g. emergency_brakes) is left out
            stats: dict[str, Any] = {m: describe([r[m] for r in rs]) for m in SUMMARY_METRICS if m in rs[0]}
            crashes = sum(r["collision"] for r in rs)
            lo, hi = wilson(crashes, len(rs))
            stats["collision_rate"] = {"rate": crashes / len(rs), "ci95_low": lo, "ci95_high": hi, "n": len(rs)}
            out[scenario][agent] = stats
    return out


def paired_differences(
    rows: list[dict[str, Any]], reference: str, metrics: tuple[str, ...] = PAIRED_METRICS
) -> dict[str, dict[str, dict[str, Any]]]:
    """{scenario: {agent: {metric: {n, mean, ci95, ci95_low, ci95_high}}}}: the per-seed
    difference agent - ``reference`` on the seeds both ran (paired), for every other agent of
    a scenario the reference ran on, with the t interval of the mean difference (a
    :data:`RATE_METRICS` flag: :func:`paired_rate_difference`). A metric missing from the rows
    is left out. In a sweep a pair is the same seed in the same cell (every cell both agents ran)."""
    by_key = {(r["scenario"], r["agent"], (r["seed"], row_cell_id(r))): r for r in rows}
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        ref_seeds = [k[2] for k in by_key if k[0] == scenario and k[1] == reference]
        if not ref_seeds:
            continue
        agents = [a for a in dict.fromkeys(r["agent"] for r in rows if r["scenario"] == scenario) if a != reference]
        out[scenario] = {}
        for agent in agents:
            pairs = [(by_key[(scenario, agent, s)], by_key[(scenario, reference, s)])
                     for s in ref_seeds if (scenario, agent, s) in by_key]
            if not pairs:
                continue
            diffs: dict[str, Any] = {}
            for m in metrics:
                if m not in pairs[0][0] or m not in pairs[0][1]:
                    continue
                if m in RATE_METRICS:
                    flags = np.array([(a[m], r[m]) for a, r in pairs], dtype=float)
                    diffs[m] = {"n": len(pairs), **paired_rate_difference(flags[:, 0], flags[:, 1])}
                    continue
                d = np.array([a[m] - r[m] for a, r in pairs], dtype=float)
                diffs[m] = {"n": int(d.size), **mean_interval(d)}  # one pair: no interval
            out[scenario][agent] = diffs
    return out


def paired_rate_difference(agent: np.ndarray, reference: np.ndarray) -> dict[str, Any]:
    """{mean, ci95, ci95_low, ci95_high} of the difference of two rates of 0/1 flags on the
    same seeds (agent minus reference): Newcombe's square-and-add interval for paired rates
    (Newcombe 1998, Stat. Med. 17:2635, with the corrected correlation of Fagerland et al.)
    from the Wilson interval of each rate.

    Not the t interval of the per-seed differences: when every pair agrees (no collision for
    either agent in 50 seeds) the differences have no variance and the t interval is
    [+0, +0], a certainty that 50 episodes do not give, and near 0 or 1 it is too narrow
    (the reason the rate itself has a Wilson interval). This one holds at any n, also n = 1.
    It is not symmetric, so ``ci95`` (a half-width) is None; the ends are in [-1, 1].
    """
    n = agent.size
    both = int(np.sum((agent > 0.5) & (reference > 0.5)))
    only_agent = int(np.sum((agent > 0.5) & (reference <= 0.5)))
    only_ref = int(np.sum((agent <= 0.5) & (reference > 0.5)))
    neither = n - both - only_agent - only_ref
    p1, p2 = (both + only_agent) / n, (both + only_ref) / n
    l1, u1 = wilson(both + only_agent, n)
    l2, u2 = wilson(both + only_ref, n)
    margins = (both + only_agent) * (only_ref + neither) * (both + only_ref) * (only_agent + neither)
    cross = both * neither - only_agent * only_ref
    corrected = cross - n / 2 if cross > n / 2 else (0.0 if cross >= 0 else cross)  # continuity-corrected
    phi = corrected / math.sqrt(margins) if margins > 0 else 0.0  # an empty margin: no correlation
    low = p1 - p2 - math.sqrt(max((p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2, 0.0))
    high = p1 - p2 + math.sqrt(max((u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2, 0.0))
    return {"mean": p1 - p2, "ci95": None, "ci95_low": max(-1.0, low), "ci95_high": min(1.0, high)}


def paired_table(paired: dict[str, dict[str, dict[str, Any]]], reference: str) -> str:
    """Markdown: mean per-seed difference to ``reference`` with its 95 % t interval."""
    metrics = [m for m in PAIRED_METRICS if any(m in d for by in paired.values() for d in by.values())]
    head = f"| scenario | agent - {reference} | n pairs | " + " | ".join(f"Δ {m} [95% CI]" for m in metrics) + " |"
    lines = [head, "|" + "---|" * (len(metrics) + 3)]
    for scenario, by_agent in paired.items():
        for agent, diffs in by_agent.items():
            n = next(iter(diffs.values()))["n"] if diffs else 0
            cells = []
            for m in metrics:
                d = diffs.get(m)
                if d is None:
                    cells.append("-")
                elif d["ci95_low"] is None:
                    cells.append(f"{d['mean']:+.3g} [n/a]")
                else:
                    cells.append(f"{d['mean']:+.3g} [{d['ci95_low']:+.3g}, {d['ci95_high']:+.3g}]")
            lines.append(f"| {scenario} | {agent} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: Metrics of the across-training-seed table (``collision``: the per-seed collision rate).
ACROSS_SEED_METRICS = ("collision", "min_front_gap_m", "accel_dev_rms", "rms_jerk", "mean_speed_mps", "return")


def training_seed_summary(
    rows: list[dict[str, Any]], groups: dict[str, list[str]], metrics: tuple[str, ...] = ACROSS_SEED_METRICS
) -> dict[str, dict[str, dict[str, Any]]]:
    """{scenario: {group: {"agents", "n", metric: {mean, ci95, ci95_low, ci95_high, per_seed}}}}.

    One trained model is one sample of its algorithm: the env seeds measure that model, not
    the training. So per scenario and group (the agents of one RL entry's training seeds),
    each member's mean over its episodes is one value (``per_seed``, in member order; for
    ``collision`` its collision rate), and the group's mean is the mean of those n values
    with the Student-t 95 % interval t(0.975, n - 1) s / sqrt(n) across them (null at n = 1;
    n = 3 training seeds: t = 4.30). Members that did not run on a scenario are left out
    (n counts those that did). The collision-rate interval is clipped to [0, 1] and widened to
    contain the Wilson interval of the members' episodes pooled (:func:`_with_pooled_rate`).
    """
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        for group, labels in groups.items():
            members = [(a, [r for r in rows if r["scenario"] == scenario and r["agent"] == a]) for a in labels]
            members = [(a, rs) for a, rs in members if rs]
            if not members:
                continue
            stats: dict[str, Any] = {"agents": [a for a, _ in members], "n": len(members)}
            for m in metrics:
                if m not in members[0][1][0]:
                    continue  # a column missing from an older episodes.csv
                x = np.array([np.mean([r[m] for r in rs]) for _, rs in members], dtype=float)
                rate_bounds = (0.0, 1.0) if m == "collision" else None  # a rate: the interval clipped to [0, 1]
                interval = mean_interval(x, rate_bounds)
                if m == "collision":
                    interval = _with_pooled_rate(interval, [[r[m] for r in rs] for _, rs in members])
                stats[m] = {**interval, "per_seed": [float(v) for v in x]}
            out.setdefault(scenario, {})[group] = stats
    return out


def _with_pooled_rate(interval: dict[str, Any], flags: list[list[float]]) -> dict[str, Any]:
    """The across-seed interval of a rate widened to contain the Wilson interval of all the
    members' episodes pooled. The t interval across training seeds measures how much the rate
    depends on the seed, not how well each seed's episodes measure it: when every seed has the
    same rate (0 collisions in 100 episodes each) it is [0, 0], a certainty no finite number of
    episodes gives; the pooled Wilson interval is that within-seed floor (0 of 300: [0, 0.013]).
    At one training seed (no across-seed interval) nothing changes."""
    if interval.get("ci95_low") is None:
        return interval
    pooled = [f for member in flags for f in member]
    low, high = wilson(int(round(sum(pooled))), len(pooled))
    # ci95 stays the t half-width (the ends were already clipped to [0, 1], not mean +- ci95)
    return {**interval, "ci95_low": min(interval["ci95_low"], low), "ci95_high": max(interval["ci95_high"], high)}


def training_seed_table(across: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Markdown: per group, the mean over training seeds [95 % t interval] and the per-seed values."""
    cols = [m for m in ACROSS_SEED_METRICS if any(m in g for by in across.values() for g in by.values())]
    names = {"collision": "collision rate"}
    head = ("| scenario | agent | training seeds | " + " | ".join(f"{names.get(m, m)} [95% CI]" for m in cols)
            + " | collision rate per seed |")
    lines = [head, "|" + "---|" * (len(cols) + 4)]
    for scenario, by_group in across.items():
        for group, g in by_group.items():
            cells = []
            for m in cols:
                d = g.get(m)
                if d is None:
                    cells.append("-")
                else:
                    digits = 3 if m in ("collision", "accel_dev_rms", "rms_jerk") else 2
                    ci = "n/a" if d["ci95"] is None else f"{d['ci95_low']:.{digits}f}, {d['ci95_high']:.{digits}f}"
                    cells.append(f"{d['mean']:.{digits}f} [{ci}]")
            per_seed = " / ".join(f"{v:.2f}" for v in g["collision"]["per_seed"]) if "collision" in g else "-"
            lines.append(f"| {scenario} | {group} | {g['n']} | " + " | ".join(cells) + f" | {per_seed} |")
    return "\n".join(lines)


def experiment_groups(experiment: dict[str, Any]) -> dict[str, list[str]]:
    """{group: agent labels} of a saved experiment (``experiment.yaml``), in agent order."""
    out: dict[str, list[str]] = {}
    for a in experiment.get("agents") or []:
        if isinstance(a, dict) and a.get("group"):
            out.setdefault(str(a["group"]), []).append(str(a.get("label") or a["agent"]))
    return out


def reference_agent(experiment: dict[str, Any], rows: list[dict[str, Any]]) -> str:
    """The experiment's ``reference`` agent label, else its first agent (as in the rows)."""
    ref = experiment.get("reference")
    if ref:
        return str(ref)
    agents = experiment.get("agents") or []
    if agents:
        first = agents[0]
        return str(first.get("label") or first.get("agent")) if isinstance(first, dict) else str(first)
    return str(rows[0]["agent"])


def comparison_table(summary: dict[str, dict[str, dict[str, Any]]]) -> str:
    """The headline markdown table, one line per scenario and agent."""
    head = ("| scenario | agent | n | collision rate [95% CI] | off road | min front gap m: mean ± CI (p5) | "
            "accel_dev_rms ± CI | rms_jerk ± CI | mean speed m/s | step ms: mean (p95) | fallbacks | emergency brakes |")
    lines = [head, "|" + "---|" * 12]
    for scenario, by_agent in summary.items():
        for agent, s in by_agent.items():
            c = s["collision_rate"]
            g, d, j, v = s["min_front_gap_m"], s["accel_dev_rms"], s["rms_jerk"], s["mean_speed_mps"]
            lines.append(
                f"| {scenario} | {agent} | {c['n']} | {c['rate']:.3f} [{c['ci95_low']:.3f}, {c['ci95_high']:.3f}] | "
                f"{s['off_road']['mean'] * s['off_road']['n']:.0f} | {_pm_p5(g, 2)} | {_pm(d, 4)} | "
                f"{_pm(j, 3)} | {v['mean']:.2f} | "
                f"{s['step_time_ms_mean']['mean']:.2f} ({s['step_time_ms_p95']['p95']:.2f}) | "
                f"{_total(s, 'fallbacks')} | {_total(s, 'emergency_brakes')} |"
            )
    return "\n".join(lines)


def _pm(stat: dict[str, Any], digits: int) -> str:
    """``mean ± ci95``; at n = 1 ``mean (n = 1)``: one episode has no interval."""
    if stat["n"] < 2:
        return f"{stat['mean']:.{digits}f} (n = 1)"
    return f"{stat['mean']:.{digits}f} ± {stat['ci95']:.{digits}f}"


def _pm_p5(stat: dict[str, Any], digits: int) -> str:
    """:func:`_pm` and the 5th percentile, ``mean ± ci95 (p5)``; at n = 1 ``mean (n = 1)``:
    one episode's p5 is its value, and repeating it reads like a second statistic."""
    if stat["n"] < 2:
        return _pm(stat, digits)
    return f"{_pm(stat, digits)} ({stat['p5']:.{digits}f})"


def _total(stats: dict[str, Any], metric: str) -> str:
    """The sum of a per-episode count over the group's episodes, "-" if not recorded."""
    if metric not in stats:
        return "-"
    return f"{stats[metric]['mean'] * stats[metric]['n']:.0f}"


def metrics_table(summary: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Means of every metric, one line per scenario and agent."""
    cols = METRIC_NAMES
    lines = ["| scenario | agent | " + " | ".join(cols) + " |", "|" + "---|" * (len(cols) + 2)]
    for scenario, by_agent in summary.items():
        for agent, s in by_agent.items():
            lines.append(f"| {scenario} | {agent} | " + " | ".join(f"{s[m]['mean']:.4g}" for m in cols) + " |")
    return "\n".join(lines)


def experiment_tasks(res: ResultsDir) -> list[EpisodeTask]:
    """Every episode of the run saved in ``res``, rebuilt from its experiment.yaml.

    A scenario YAML file of the run (``scenario_files``, absolute paths) that is no longer
    there - the folder was copied to another machine, or the file moved - is stood in for by
    the run's saved resolved config ``config/scenario-<s>.yaml``: the scenario with the
    experiment's overrides applied, which applying them again leaves as it is, so the same
    episodes follow. Raises (ConfigError, ...) saying why when the run cannot be rebuilt.
    """
    from agents.evaluation.experiment import Experiment, _normalize_agents  # noqa: PLC0415
    from av_mpc_env.config import from_dict  # noqa: PLC0415

    data = _normalize_agents(dict(res.experiment()))
    files = data.get("scenario_files")
    if isinstance(files, dict):
        data["scenario_files"] = {name: _scenario_file(res, name, path) for name, path in files.items()}
    return tasks_of(from_dict(Experiment, data, where="experiment.yaml"))


def _scenario_file(res: ResultsDir, name: str, path: Any) -> Any:
    """``path`` if it is a file, else the run's saved config of scenario ``name`` if there is one."""
    saved = res.config_path(f"scenario-{name}")
    if isinstance(path, str) and not Path(path).is_file() and saved.is_file():
        return str(saved)
    return path


def progress_line(path: str | Path) -> str:
    """``"n of m episodes done"``, saying so plainly when the run is incomplete, has rows of no
    episode of it, or could not be checked (:func:`run_status`)."""
    return run_status(ResultsDir(path))[0]


def run_status(res: ResultsDir) -> tuple[str, set[tuple[str, str, int, str]] | None]:
    """(the progress line, the keys of the experiment's episodes; None if it cannot be rebuilt).

    Rows count by key (:attr:`EpisodeTask.key`), as ``--resume`` matches them: a row of
    another seed, agent, scenario or cell (a hand edit) is no episode of the run, so it is not
    counted, the report leaves it out, and the line says how many there are (a resume's final
    rewrite of episodes.csv keeps the experiment's rows only: ResultsDir.finalize).
    """
    rows = res.done_keys()
    errors = len(res.final_errors())  # failed episodes without a row
    failed = f", {errors} failed" if errors else ""
    try:
        keys = {t.key for t in experiment_tasks(res)}
    except (ValueError, TypeError, KeyError, OSError) as exc:  # ConfigError is a ValueError
        return (f"{len(rows)} episodes done{failed}; completeness not checked: the run's experiment cannot be "
                f"rebuilt ({exc}); restore what that names and report again"), None
    done, total = len(rows & keys), len(keys)
    if done < total:
        line = (f"INCOMPLETE: {done} of {total} episodes done{failed}; complete the run with "
                f"av-mpc evaluate <the same arguments, without --only-agent or --only-scenario> --out {res.path} --resume")
    else:
        line = f"{done} of {total} episodes done{failed}"
    foreign = sorted(rows - keys)
    if foreign:
        scenario, agent, seed, cell = foreign[0]
        first = f"{scenario}, {agent}, seed {seed}" + (f", cell {cell}" if cell else "")
        line += (f"; episodes.csv has {len(foreign)} row(s) that are no episode of this experiment (another seed, "
                 f"agent, scenario or sweep cell; first: {first}): not counted and left out of the tables; "
                 f"av-mpc evaluate <the same arguments> --out {res.path} --resume drops them from the file")
    return line, keys


def write_report(path: str | Path, figures: bool = True) -> dict[str, Any]:
    """(Re)build summary.json, report.md and the figures of a results directory.

    :param figures: draw the figures; False (``--no-figures``) draws none, and report.md links
        the ones ``figures/`` already has (as they were drawn) among those a drawing report
        would link: a quick rebuild of the tables does not lose the figures.
    """
    res = ResultsDir(path)
    experiment = res.experiment()
    status, keys = run_status(res)
    rows = res.read_rows(keys)  # the experiment's episodes (all rows if it cannot be rebuilt)
    for note in res.damage():  # the report skips them; `av-mpc evaluate --resume` repairs the file
        print(f"warning: {res.episodes_csv}: {note}", file=sys.stderr)
    if not rows:
        failed = res.final_errors()
        mine = " of its experiment" if keys is not None and res.done_keys() else ""
        raise ValueError(f"{res.episodes_csv} has no finished episode{mine} yet" + (
            f": all {len(failed)} episodes that ran failed (see {res.path / 'errors.jsonl'})" if failed else ""))
    summary = summarize(rows)
    reference = reference_agent(experiment, rows)
    paired = paired_differences(rows, reference)
    across = training_seed_summary(rows, experiment_groups(experiment))
    errors = res.final_errors()  # episodes without a row: a failure that a resume completed is not one
    write_atomic(res.path / "summary.json",  # a full disk leaves the old file, never a torn one
                 json.dumps({"experiment": experiment, "episodes": len(rows), "errors": len(errors), "groups": summary,
                             "reference": reference, "paired": paired, "training_seeds": across}, indent=2))
    figure_files = make_figures(res, experiment, summary, draw=figures)
    md = [f"# {experiment.get('name', 'experiment')}", "", experiment.get("description", "").strip(), "",
          f"**{status}.**", "",
          f"{len(rows)} episodes, {len(errors)} errors (failed episodes without a row; errors.jsonl). Randomized variants: {experiment.get('randomized')}. "
          f"{seeds_text(experiment, rows, res)}", "",
          "Intervals: 95 % Student t for means (none at n = 1), Wilson for the collision rate.", "",
          comparison_table(summary), "",
          f"## Paired differences to {reference}", "",
          f"Per seed, agent minus {reference} on the same seeds; mean and 95 % t interval (collision: "
          "Newcombe's interval of the difference of two paired rates, from their Wilson intervals). "
          "An interval that excludes 0 is a difference the seeds support.", "",
          paired_table(paired, reference) if any(paired.values()) else f"(no other agent ran where {reference} ran)", "",
          *(_across_section(across) if across else []),
          "## All metrics (means)", "", metrics_table(summary), ""]
    sweep_md, sweep_files = write_sweep_outputs(res, rows, figures)  # a sweep's cells (sweep_figures.py)
    md += sweep_md
    md += [f"![{f.stem}](figures/{f.name})" for f in figure_files + sweep_files]
    md += ["", *video_links(res.path)]
    write_atomic(res.path / "report.md", "\n".join(md) + "\n")
    return summary


def t_quantiles_text(ns: list[int]) -> str:
    """'n = 2: t = 12.71; n = 3: t = 4.30' for the sample sizes that occur (no interval at n = 1)."""
    parts = [f"n = {n}: t = {t_quantile(n):.2f}" if n > 1 else "n = 1: no interval" for n in sorted(set(ns))]
    return "; ".join(parts)


def _across_section(across: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    ns = [g["n"] for by in across.values() for g in by.values()]
    return ["## Across training seeds", "",
            "One trained model is one sample of its algorithm. Per agent, each training seed's mean over "
            "its episodes is one value; the table gives the mean of those values with the 95 % Student-t "
            f"interval across the training seeds that ran (n - 1 degrees of freedom; {t_quantiles_text(ns)}), "
            "and the per-seed collision rates. The per-seed rows are in the table above.", "",
            training_seed_table(across), ""]


def seeds_text(experiment: dict[str, Any], rows: list[dict[str, Any]], res: ResultsDir) -> str:
    """Which seeds ran, naming the scenarios that ran once because they do not depend on it
    (by their saved config: in an interrupted run a randomized scenario may have one seed so far)."""
    first, episodes = int(experiment["seed"]), int(experiment["episodes"])
    text = f"Seeds {first}..{first + episodes - 1}." if episodes > 1 else f"Seed {first}."
    once = [s for s in dict.fromkeys(r["scenario"] for r in rows)
            if episodes > 1 and len({r["seed"] for r in rows if r["scenario"] == s}) == 1
            and not _seed_matters(res, s)]
    if once:
        text += (f" {', '.join(once)}: the same episode for every seed (default variant, no background "
                 f"traffic), run once: n = 1.")
    return text


def _seed_matters(res: ResultsDir, scenario: str) -> bool:
    """Whether the run's saved config of ``scenario`` draws a new episode per seed (False when
    the config was not saved or is damaged: the rows are then the only evidence)."""
    from agents.evaluation.experiment import seed_matters  # noqa: PLC0415
    from av_mpc_env.config import ConfigError, from_dict  # noqa: PLC0415
    from av_mpc_env.env_config import ScenarioConfig  # noqa: PLC0415

    try:
        saved = res.saved_config(f"scenario-{scenario}")
        return bool(saved) and seed_matters(from_dict(ScenarioConfig, saved, where=f"config/scenario-{scenario}.yaml"))
    except ConfigError:
        return False
