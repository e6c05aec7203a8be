"""Animations of runs (workbench.batch.animation): frames at the recorded poses, frame count, size limit, the CLI's words."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image, ImageSequence

from cosim_testfmus import write
from workbench.batch.animation import (AnimationOptions, AnimationScene, NothingToAnimate, RobotRecording, animate,
                                       robot_recordings)
from workbench.cosim.scenario_file import load_scenario
from workbench.errors import WorkbenchError
from workbench.robot import load_prototype


@pytest.fixture(scope="module")
def plant_run():
    """A 0.4 s recording of the Exudyn plant under a PD loop about a moving reference: q, qd and its own x, y, z."""
    from workbench.plant import Plant

    proto = load_prototype(1)
    plant = Plant(proto)
    out = plant.reset(pose=(0.92, 0.04, -0.03))
    q0 = np.array(plant.slider_states()[:3])
    h, n = 1e-3, 400
    t = np.arange(n + 1) * h
    qd = q0 + 0.02 * np.sin(2 * np.pi * 2.0 * t)[:, None] * np.array([1.0, -0.5, 0.3])
    q, pose = [q0], [plant.pose()[:3]]
    weight = proto.total_weight / 3
    for k in range(n):
        s = plant.slider_states()
        e = qd[k] - np.array(s[:3])
        plant.advance(*(weight + 2.5e5 * e - 2.5e4 * np.array(s[3:])), h)
        q.append(plant.slider_states()[:3])
        pose.append(plant.pose()[:3])
    plant.close()
    del out
    return proto, t, np.array(q), qd, np.array(pose)


def _frames(path):
    with Image.open(path) as im:
        return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]


def _magenta_centre(frame: np.ndarray) -> np.ndarray:
    """Centroid (x, y pixels from the top left) of the platform-centre marker's pure magenta pixels."""
    r, g, b = (frame[..., k].astype(int) for k in range(3))
    ys, xs = np.nonzero((r > 230) & (g < 40) & (b > 230))
    assert len(xs) >= 9, "the centre marker is not in the frame"
    return np.array([xs.mean(), ys.mean()])


@pytest.mark.parametrize("magnify", [None, 500.0])
def test_first_and_last_frames_show_the_recorded_platform_centre(plant_run, tmp_path, magnify):
    proto, t, q, qd, pose = plant_run
    rec = RobotRecording("plant", proto.geometry, t, q, qd)
    scene = AnimationScene([rec], AnimationOptions(fps=20, duration=0.5, dpi=70, magnify=magnify))
    try:
        result = scene.write(tmp_path / "a.gif")
        frames = _frames(result.gif)
        assert result.samples[0] == 0 and result.samples[-1] == len(t) - 1
        for j in (0, len(frames) - 1):
            k = result.samples[j]
            want = scene.project(0, pose[k])[0]  # the plant's own recorded centroid, by the axes' projection
            got = _magenta_centre(frames[j])
            # the marker is a disc of about 6 px; its pixels' centroid is its centre to antialiasing (< 0.5 px);
            # the forward kinematics of the recorded q meets the plant's pose to its constraint tolerance (< 1e-6 m,
            # well under a pixel of about 2 mm here)
            np.testing.assert_allclose(got, want, rtol=0, atol=1.0)
        # the robot is drawn at the recorded pose whatever the magnification; the zoom shows the magnified error
        assert result.magnify == (magnify if magnify is not None else scene.magnify)
    finally:
        scene.close()


def test_forward_kinematics_of_the_recorded_q_is_the_plants_pose(plant_run):
    from workbench.robot.kinematics import forward_kinematics

    proto, t, q, qd, pose = plant_run
    # the plant's closed loop is solved to the integrator's constraint tolerance: 1e-6 m is far below a pixel
    np.testing.assert_allclose(forward_kinematics(proto.geometry, q).centroid, pose, rtol=0, atol=1e-6)


def test_a_short_animation_has_its_frames_its_size_and_moves(plant_run, tmp_path):
    proto, t, q, qd, pose = plant_run
    rec = RobotRecording("plant", proto.geometry, t, q, qd)
    opts = AnimationOptions(fps=15, duration=0.8, dpi=60, max_bytes=2_000_000)
    r = animate([rec, rec], tmp_path / "two.gif", opts)
    frames = _frames(r.gif)
    assert r.frames == 12 == len(frames)  # 0.8 s at 15 fps; Pillow would merge identical frames into one
    assert r.gif.stat().st_size == r.size_bytes <= opts.max_bytes
    assert frames[0].shape == (round(5.2 * 60), round(2 * 6.4 * 60), 3)
    for a, b in zip(frames, frames[1:]):
        assert np.any(a != b)
    with Image.open(r.gif) as im:
        durations = [f.info["duration"] for f in ImageSequence.Iterator(im)]
    assert set(durations) == {60, 70}  # a GIF's clock ticks in 10 ms: 15 fps alternates them
    assert sum(durations) == pytest.approx(1000 * 12 / 15, abs=10)
    assert r.speed == pytest.approx(0.4 / 0.8, rel=1e-12)


def test_a_gif_over_the_limit_is_rendered_again_smaller(plant_run, tmp_path):
    proto, t, q, qd, pose = plant_run
    rec = RobotRecording("plant", proto.geometry, t, q, qd)
    r = animate([rec], tmp_path / "small.gif", AnimationOptions(fps=10, duration=1.0, dpi=90, max_bytes=40_000))
    assert r.size_bytes <= 40_000 and r.dpi < 90
    assert len(_frames(r.gif)) == 10


@pytest.mark.parametrize("kwargs, words", [
    ({"fps": 0}, "fps"), ({"fps": 120}, "fps"), ({"duration": 20.0}, "duration"), ({"magnify": 0.5}, "magnification"),
])
def test_bad_options_are_one_clear_error(kwargs, words):
    with pytest.raises(WorkbenchError, match=words):
        AnimationOptions(**kwargs)


def test_a_scenario_without_a_robot_plant_has_nothing_to_animate(tmp_path):
    write(tmp_path / "traj.toml", """
        f = 0.5
        nH = 1
        q0 = [0.30, 0.31, 0.32]
        a = [[0.01], [0.0], [0.0]]
        b = [[0.0], [0.0], [0.0]]
    """)
    sc = load_scenario(write(tmp_path / "s.toml", """
        stop = 1.0
        step = 0.01
        [fmus.traj]
        fmu = "trajectory"
        parameters = { trajectory_file = "file:traj.toml" }
    """))
    with pytest.raises(NothingToAnimate, match="nothing to animate: scenario s.toml has no robot plant"):
        robot_recordings(sc, np.linspace(0, 1, 11), {"traj.qd1": np.zeros(11)})


@pytest.mark.parametrize("scenario, geometry", [
    ("scenarios/examples/pdplus_prototype2.toml", "2"),
    ("scenarios/rig/base.toml", "3"),  # the rig: Prototype 3's geometry under its transmission and payload
])
def test_the_plant_of_a_scenario_and_its_recorded_columns(scenario, geometry):
    from pathlib import Path

    sc = load_scenario(Path(__file__).resolve().parents[1] / scenario)
    t = np.linspace(0, 1, 5)
    cols = {f"{n}{i}": np.full(5, 0.25) for n in ("plant.q", "traj.qd") for i in (1, 2, 3)}
    (rec,) = robot_recordings(sc, t, cols)
    assert rec.geometry == load_prototype(geometry).geometry
    np.testing.assert_array_equal(rec.qd, 0.25)
    del cols["plant.q2"]
    with pytest.raises(NothingToAnimate, match="does not record plant.q2"):
        robot_recordings(sc, t, cols)


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    from workbench.fmu.builder import build_fmu

    d = tmp_path_factory.mktemp("animfmus")
    for name in ("controller", "plant", "trajectory"):
        build_fmu(name, d)
    return d


def _cli(capsys, *args):
    from workbench.cli import main

    code = main(["run", *args, "--no-plots", "--progress", "off"])
    out = capsys.readouterr()
    return code, out.out.strip().splitlines(), out.err.strip().splitlines()


def test_run_animate_writes_the_gif_of_the_run(fmu_dir, tmp_path, capsys):
    from pathlib import Path

    examples = Path(__file__).resolve().parents[1] / "scenarios" / "examples"
    sc = write(tmp_path / "short.toml", f"""
        extends = "{examples / 'pdplus_prototype1.toml'}"
        stop = 0.3
        record = ["traj.qd1", "traj.qd2", "traj.qd3", "plant.q1", "plant.q2", "plant.q3"]
    """)
    out = tmp_path / "out"
    code, lines, err = _cli(capsys, str(sc), "-o", str(out), "--fmu-dir", str(fmu_dir), "--no-build", "--animate",
                            "--fps", "10")
    assert code == 0, err
    (line,) = [x for x in lines if x.startswith("animation:")]
    assert f"{out / 'animation.gif'}" in line and "3 frames at 10 fps" in line and "platform error drawn x" in line
    frames = _frames(out / "animation.gif")
    assert len(frames) == 3 and frames[0].shape[:2] == (416, 512)  # a panel of 6.4 x 5.2 in at 80 dpi


def test_run_animate_without_a_robot_plant_says_so_in_one_line(fmu_dir, tmp_path, capsys):
    write(tmp_path / "traj.toml", """
        f = 0.5
        nH = 1
        q0 = [0.30, 0.31, 0.32]
        a = [[0.01], [0.0], [0.0]]
        b = [[0.0], [0.0], [0.0]]
    """)
    sc = write(tmp_path / "traj_only.toml", """
        stop = 0.1
        step = 0.01
        record = ["traj.qd1"]
        [fmus.traj]
        fmu = "trajectory"
        parameters = { trajectory_file = "file:traj.toml" }
    """)
    code, lines, err = _cli(capsys, str(sc), "-o", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir), "--no-build",
                            "--animate")
    assert code == 0, err
    assert lines[-1:] == [
        "workbench run: nothing to animate: scenario traj_only.toml has no robot plant (an FMU 'plant' or 'rig_plant')"]
    assert not (tmp_path / "o" / "animation.gif").exists()


def test_run_animate_refuses_a_bad_option_before_running(tmp_path, capsys):
    code, lines, err = _cli(capsys, str(tmp_path / "never_read.toml"), "--animate", "--fps", "0")
    assert code == 2 and err == ["workbench run: error: animation fps: expected a number in (0, 50], got 0.0"]


def test_the_study_report_says_where_model_2_did_not_run(plant_run, tmp_path):
    """The study's section from its runs' folders: Model 1's run animated, Model 2's failed run said in its place."""
    from pathlib import Path
    from types import SimpleNamespace

    from workbench.study import animations

    proto, t, q, qd, pose = plant_run
    examples = Path(__file__).resolve().parents[1] / "scenarios" / "examples"
    run = tmp_path / "runs" / "p1-complete"
    write(run / "scenario.toml", f'extends = "{examples / "pdplus_prototype1.toml"}"\n')
    names = [f"traj.qd{i}" for i in (1, 2, 3)] + [f"plant.q{i}" for i in (1, 2, 3)]
    np.savetxt(run / "results.csv", np.column_stack([t, qd, q]), delimiter=",", header=",".join(["time"] + names),
               comments="")
    coords = {"prototype": "1", "trajectory": "1", "seed": "0"}
    outcomes = [SimpleNamespace(run_id="p1-complete", status="ok", error="", coords={**coords, "model": "complete"}),
                SimpleNamespace(run_id="p1-reduced", status="failed", error="the controller FMU failed at t=0.2 s",
                                coords={**coords, "model": "reduced"})]
    batch = SimpleNamespace(outcomes=outcomes, out_dir=tmp_path)
    page = animations.animations_section(batch, ["1"], tmp_path)
    assert "data:image/gif;base64," in page
    assert ("Model 2 (relevant) did not run for prototype 1 on test trajectory 1, seed 0: its run p1-reduced failed: "
            "the controller FMU failed at t=0.2 s.") in page
    frames = _frames(tmp_path / "animation_prototype1.gif")
    assert frames[0].shape[1] == 512  # one panel: Model 1's
    assert "(reused" not in page and "(reused" in animations.animations_section(batch, ["1"], tmp_path)


def test_study_animations_rendered_in_workers_are_the_same(plant_run, tmp_path):
    """The study report renders its animations in worker processes beside the rest: the same GIF, byte for byte."""
    from pathlib import Path
    from types import SimpleNamespace

    from workbench.study import animations

    proto, t, q, qd, pose = plant_run
    examples = Path(__file__).resolve().parents[1] / "scenarios" / "examples"
    names = [f"traj.qd{i}" for i in (1, 2, 3)] + [f"plant.q{i}" for i in (1, 2, 3)]
    gifs = []
    for workers in (0, 1):
        out = tmp_path / f"workers{workers}"
        run = out / "runs" / "p1-complete"
        write(run / "scenario.toml", f'extends = "{examples / "pdplus_prototype1.toml"}"\n')
        np.savetxt(run / "results.csv", np.column_stack([t, qd, q]), delimiter=",", header=",".join(["time"] + names),
                   comments="")
        outcomes = [SimpleNamespace(run_id="p1-complete", status="ok", error="",
                                    coords={"prototype": "1", "trajectory": "1", "seed": "0", "model": "complete"})]
        batch = SimpleNamespace(outcomes=outcomes, out_dir=out)
        page = animations.start_animations(batch, ["1"], out, workers=workers).section()
        assert "data:image/gif;base64," in page and "(reused" not in page
        gifs.append((out / "animation_prototype1.gif").read_bytes())
    assert gifs[0] == gifs[1]
