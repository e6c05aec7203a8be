"""The study: the verdict rule, the study matrices, and one small study end to end."""

import csv
import json
import math
from pathlib import Path

import pytest

from workbench.batch.matrix import load_matrix
from workbench.cli import main as cli_main
from workbench.errors import ScenarioError
from workbench.study.study_run import default_matrix, noise_sweep_matrix, study_jobs
from workbench.study.verdict import diagnosis, verdict


def _rms(diffs: dict[str, list[float]]) -> dict:
    """Model 1 at 1 mm on two trajectories; Model 2 at 1 + d per seed."""
    out = {}
    for seed, ds in diffs.items():
        for t, d in zip(("1", "2"), ds):
            out[("complete", t, seed)] = 1.0
            out[("reduced", t, seed)] = 1.0 + d
    return out


@pytest.mark.parametrize("diffs, word", [
    ({"0": [-0.10, -0.12], "1": [-0.08, -0.09], "2": [-0.11, -0.10]}, "confirmed"),
    ({"0": [0.10, 0.12], "1": [0.08, 0.09], "2": [0.11, 0.10]}, "refuted"),
    ({"0": [-0.10, -0.12], "1": [0.08, 0.09], "2": [0.01, -0.02]}, "inconclusive"),
    ({"0": [0.0, 0.0], "1": [0.0, 0.0]}, "refuted"),      # identical models: not better
    ({"0": [-0.5, -0.5]}, "inconclusive"),                # one seed: no interval
])
def test_verdict_rule(diffs, word):
    v = verdict("1", _rms(diffs))
    assert v.word == word
    assert v.n_seeds == len(diffs)
    # the per-seed statistic is the mean over trajectories of the relative difference, in percent
    assert v.per_seed[0] == pytest.approx(100 * sum(diffs["0"]) / 2, rel=1e-12)
    assert v.paper == pytest.approx(-14.6)


def test_verdict_ignores_incomplete_seeds():
    rms = _rms({"0": [-0.1, -0.1], "1": [-0.1, -0.1]})
    rms[("complete", "1", "2")] = 1.0  # seed 2 has no Model 2 run: left out
    assert verdict("3", rms).n_seeds == 2


def test_diagnosis_names_the_dominant_error():
    rms = {("true", "1"): 0.01, ("true-linear", "1"): 0.1, ("complete", "1"): 0.11}
    d = diagnosis("3", rms)
    assert d.dominant == "model class" and d.class_ratio == pytest.approx(10.0)
    rms = {("true", "1"): 0.01, ("true-linear", "1"): 0.011, ("complete", "1"): 0.05}
    assert diagnosis("1", rms).dominant == "estimates"
    assert diagnosis("1", {("complete", "1"): 0.05}).dominant == ""


def test_study_matrices_and_their_identifications(tmp_path):
    variables = {"identified": str(tmp_path), "ident_noise": "1"}
    m = load_matrix(default_matrix(), variables=variables)
    # 3 prototypes x 4 trajectories x (2 identified models x 5 seeds + 2 unsimplified models and
    # 3 references x 1 seed)
    assert len(m.runs) == 3 * 4 * (2 * 5 + 2 + 3)
    jobs = study_jobs(m)
    assert len([j for j in jobs if j.simplify]) == 15 and len([j for j in jobs if not j.simplify]) == 3
    run = next(r for r in m.runs if r.coord("model") == "reduced" and r.coord("seed") == "3")
    model = dict(run.overrides)["fmus.ctrl.parameters.model"]
    assert model == f"file:{tmp_path}/noise1/prototype{run.coord('prototype')}/seed3/reduced.toml"
    sweep = load_matrix(noise_sweep_matrix(), variables=variables)
    # the minimum: 4 noise levels x 3 prototypes x 4 trajectories x 5 seeds, for both models
    assert len(sweep.runs) == 4 * 3 * 4 * 5 * 2
    assert {j.level for j in study_jobs(sweep)} == {"0.25", "1", "4", "16"}


def test_study_matrix_outside_the_study_says_which_command(capsys, tmp_path):
    assert cli_main(["batch", str(default_matrix()), "-o", str(tmp_path / "b")]) != 0
    err = capsys.readouterr().err
    assert "{identified}" in err and "workbench study" in err and len(err.strip().splitlines()) == 1
    assert cli_main(["run", str(default_matrix()), "-o", str(tmp_path / "r")]) != 0
    err = capsys.readouterr().err
    assert "workbench study --matrix matrix.toml" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists() and not (tmp_path / "b").exists()


def test_exclude_refuses_unknown_axes_and_values(tmp_path):
    base = default_matrix().parent / "base.toml"
    for body, text in (("[[exclude]]\nmodle = 'pd'\n", "an axis of the matrix"),
                       ("[[exclude]]\nseed = '7'\n", "value names of the axis")):
        f = tmp_path / "m.toml"
        f.write_text(f"scenario = {str(base)!r}\n[axes.seed]\nkey = 'seed'\nvalues = [0, 1]\n" + body)
        with pytest.raises(ScenarioError, match=text):
            load_matrix(f)


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    code = cli_main(["study", "-o", str(out), "--only", "prototype=1", "--only", "trajectory=1",
                     "--only", "seed=0,1", "--progress", "off", "--robustness-draws", "2"])
    return out, code


def test_small_study_end_to_end(small_study):
    out, code = small_study
    assert code == 0
    with open(out / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    # Model 1 and Model 2 for two seeds; the unsimplified models and the three references for seed 0
    assert sorted(r["model"] for r in rows) == sorted(["complete", "complete", "reduced", "reduced",
                                                       "complete-nosimp", "reduced-nosimp",
                                                       "true", "true-linear", "pd"])
    for r in rows:
        assert r["status"] == "ok" and math.isfinite(float(r["rms_error_mm"]))
        if r["model"] in ("complete", "reduced", "complete-nosimp", "reduced-nosimp"):
            assert r["ident_seed"] == r["seed"] and int(r["n_parameters"]) > 0
        elif r["model"] == "pd":
            assert r["n_parameters"] == "0" and r["ident_seed"] == ""
    # each seed identified its own models: different values, same structure
    a = (out / "identification/models/noise1/prototype1/seed0/complete.toml").read_text()
    b = (out / "identification/models/noise1/prototype1/seed1/complete.toml").read_text()
    assert a != b
    with open(out / "verdict.csv") as fh:
        v = list(csv.DictReader(fh))
    assert len(v) == 1 and v[0]["verdict"] in ("confirmed", "refuted", "inconclusive") and v[0]["n_seeds"] == "2"


def test_small_study_report_answers_first_without_machine_paths(small_study):
    out, _ = small_study
    page = (out / "index.html").read_text()
    assert page.index("Verdict") < page.index("Table V") < page.index("Table VIII") < page.index("Table II")
    # the robustness section: Models 1 and 2 of seed 0, two draws each, on one figure
    assert page.index("Table V") < page.index("Robustness to the identification") < page.index("Table VIII")
    for kind in ("complete", "reduced"):
        rob = json.loads((out / "robustness" / "prototype1" / kind / "robustness.json").read_text())
        assert rob["draws"] == 2 and rob["n_ok"] == 2 and rob["seed"] == 0
    for fig in ("fig4.png", "fig5.png", "fig8.png", "fig9.png", "robustness_prototype1.png"):
        assert (out / fig).is_file() and fig in page
    # test trajectory 1 under Model 1 and Model 2 side by side (tests/test_animation.py checks the frames)
    assert (out / "animation_prototype1.gif").is_file() and "data:image/gif;base64," in page
    assert "Commit " in page and "numpy " in page  # the footer
    repo = str(Path(__file__).resolve().parents[1])
    assert str(out) not in page and repo not in page
