"""Figures that show the manoeuvre, and episode videos (av-mpc evaluate --video)."""

from __future__ import annotations

import shutil
import sys

import gymnasium as gym
import numpy as np
import pytest
import yaml
from matplotlib.text import Text

import av_mpc_env
from agents.evaluation.cli import main
from agents.evaluation.figures import Scene, changes_lane, jerk_limit, time_figure, xy_figure
from agents.evaluation.results import ResultsDir
from agents.evaluation.video import VideoRecorder, video_format

pytest.importorskip("imageio")
LANE = {"scenario": "fig-lane", "duration_s": 4.0, "road": {"lanes": 2}, "ego": {"lane": 0, "speed_mps": 20.0},
        "task": {"target_lane": 1, "desired_speed_mps": 20.0}}
# a stopped vehicle 30 m ahead at 20 m/s: even -6 m/s^2 cannot stop in time
CRASH = {"scenario": "fig-crash", "duration_s": 3.0, "road": {"lanes": 2}, "ego": {"lane": 0, "speed_mps": 20.0},
         "vehicles": [{"lane": 0, "x_m": 30.0, "speed_mps": 0.0}]}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fig")
    paths = []
    for data in (LANE, CRASH):
        p = tmp / f"{data['scenario']}.yaml"
        p.write_text(yaml.safe_dump(data), encoding="utf-8")
        paths += ["--scenario", str(p)]
    out = tmp / "run"
    assert main(["evaluate", *paths, "--agent", "idm", "--episodes", "1", "--video", "--quiet", "--out", str(out)]) == 0
    return ResultsDir(out)


def _traces(res: ResultsDir, scenario: str) -> dict:
    return {"idm": res.read_trace(scenario, "idm", 0)}


def test_lateral_scenario_gets_lateral_panel_and_xy_plot(run) -> None:
    scene = Scene.of(run, "fig-lane")
    traces = _traces(run, "fig-lane")
    assert changes_lane(traces, scene)
    assert len(time_figure(traces, scene, set(), True, "t").axes) == 5
    assert (run.path / "figures" / "fig-lane_seed0.png").is_file()
    assert (run.path / "figures" / "fig-lane_seed0_xy.png").is_file()
    ax = xy_figure(traces, scene, set(), "t").axes[0]
    assert ax.get_ylim()[0] > ax.get_ylim()[1]  # lane 0 on top, as in the video


def test_longitudinal_scenario_has_four_panels_and_collision_marker(run) -> None:
    scene = Scene.of(run, "fig-crash")
    traces = _traces(run, "fig-crash")
    assert not changes_lane(traces, scene)
    assert not (run.path / "figures" / "fig-crash_seed0_xy.png").exists()
    row = next(r for r in run.read_rows() if r["scenario"] == "fig-crash")
    assert row["collision"] == 1.0
    fig = time_figure(traces, scene, {"idm"}, False, "t")
    assert len(fig.axes) == 4
    markers = [ln for ln in fig.axes[0].lines if ln.get_marker() == "X"]
    assert len(markers) == 1 and markers[0].get_xdata()[0] == pytest.approx(traces["idm"]["t_s"][-1])


def test_jerk_axis_from_data_with_clipped_peak_annotated(run) -> None:
    scene = Scene.of(run, "fig-crash")
    tr = dict(_traces(run, "fig-crash")["idm"])
    band = scene.bands["comfort_jerk_mps3"]
    lim = jerk_limit({"idm": tr}, band)
    assert lim >= np.percentile(np.abs(tr["jerk_mps3"]), 99.5)
    spiked = tr["jerk_mps3"].copy()
    spiked[10] = -50 * lim  # one sample far beyond the percentile
    tr["jerk_mps3"] = spiked
    ax = time_figure({"idm": tr}, scene, set(), False, "t").axes[3]
    lo, hi = ax.get_ylim()
    assert hi < 50 * lim and lo == -hi
    assert any("clipped" in t.get_text() and "peak" in t.get_text() for t in ax.texts)


def test_clipped_peak_labels_close_in_time_do_not_overlap(run) -> None:
    """Two agents peaking 0.1 s apart: their labels were drawn at the peaks, one over the other."""
    scene = Scene.of(run, "fig-lane")  # 4 s: two spikes stay above the axis' 99.5th percentile
    base = dict(_traces(run, "fig-lane")["idm"])
    lim = jerk_limit({"idm": base}, scene.bands["comfort_jerk_mps3"])
    traces = {}
    for name, i in (("a", 10), ("b", 15)):
        tr = dict(base)
        tr["jerk_mps3"] = tr["jerk_mps3"].copy()
        tr["jerk_mps3"][i] = -50 * lim
        traces[name] = tr
    fig = time_figure(traces, scene, set(), False, "t")
    fig.canvas.draw()
    # the label boxes (the Annotation's own extent includes its arrow)
    boxes = [Text.get_window_extent(t) for t in fig.axes[3].texts if "clipped" in t.get_text()]
    assert len(boxes) == 2 and not boxes[0].overlaps(boxes[1])


def test_videos_real_time_and_linked(run) -> None:
    import imageio.v2 as iio

    for scenario in ("fig-lane", "fig-crash"):
        row = next(r for r in run.read_rows() if r["scenario"] == scenario)
        path = run.path / "videos" / scenario / "idm" / f"seed0.{video_format()}"
        reader = iio.get_reader(path)
        assert reader.get_meta_data()["fps"] == pytest.approx(10.0)  # policy_frequency: real time
        assert reader.count_frames() == row["decision_steps"] + 1  # reset + every step
        frame = reader.get_data(1)
        assert frame.std() > 5  # not a blank (black) frame
        assert f"(videos/{scenario}/idm/seed0." in (run.path / "report.md").read_text(encoding="utf-8")


def test_gif_fallback_and_missing_imageio_message(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    assert video_format() == "gif"
    env = gym.make(av_mpc_env.env_id("cut-in"), render_mode="rgb_array")
    env.reset(seed=0)
    rec = VideoRecorder(env, tmp_path / "a.gif", fps=10.0)
    for _ in range(3):
        rec.capture()
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    rec.close()
    from PIL import Image

    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames == 3 and im.info["duration"] == 100
    monkeypatch.setitem(sys.modules, "imageio", None)
    assert main(["evaluate", "--agent", "idm", "--video", "--out", str(tmp_path / "x")]) == 2
    assert 'pip install "av-mpc[video]"' in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_scene_takes_bands_from_the_run_and_margins_from_the_agent_configs(tmp_path) -> None:
    res = ResultsDir(tmp_path)
    (tmp_path / "config").mkdir()
    res.config_path("scenario-s").write_text(yaml.safe_dump({"metrics": {"comfort_jerk_mps3": [-2.0, 2.0]}}))
    res.config_path("agent-mpc").write_text(yaml.safe_dump({"reference": {"d_bar_gap_m": 7.0}}))
    res.config_path("agent-idm").write_text(yaml.safe_dump({"accel_max_mps2": 2.0}))
    scene = Scene.of(res, "s", ("mpc", "idm"))
    assert scene.bands["comfort_jerk_mps3"] == [-2.0, 2.0]
    assert scene.bands["hard_accel_mps2"] == list(av_mpc_env.env_config.MetricsConfig().hard_accel_mps2)
    assert (scene.lanes, scene.lane_width_m) == (2, 4.0)  # RoadConfig defaults: no road section saved
    assert scene.leader_margins_m == {"mpc": 7.0, "idm": 0.0}


def test_report_without_figures_keeps_linking_the_drawn_ones(run, tmp_path) -> None:
    """--no-figures redraws no figure; report.md still links the time series and x-y figures
    (and the videos), as the drawing report did; a deleted figure is not linked."""
    copy = tmp_path / "run"
    shutil.copytree(run.path, copy)
    drawn = {p.name: p.stat().st_mtime_ns for p in (copy / "figures").iterdir()}
    assert set(drawn) == {"fig-lane_seed0.png", "fig-lane_seed0_xy.png", "fig-crash_seed0.png"}
    assert main(["report", str(copy), "--no-figures"]) == 0
    assert (copy / "report.md").read_text(encoding="utf-8") == (run.path / "report.md").read_text(encoding="utf-8")
    assert {p.name: p.stat().st_mtime_ns for p in (copy / "figures").iterdir()} == drawn  # none redrawn
    (copy / "figures" / "fig-lane_seed0_xy.png").unlink()
    assert main(["report", str(copy), "--no-figures"]) == 0
    report = (copy / "report.md").read_text(encoding="utf-8")
    assert "fig-lane_seed0_xy.png" not in report and "](figures/fig-crash_seed0.png)" in report
