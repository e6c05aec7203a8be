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
from workbench.study.paper_data import PAPER_CLAIMS, RMS_TABLES, table_difference
from workbench.study.verdict import diagnosis, size_word, verdict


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
    assert v.paper == pytest.approx(-15.4)


def test_paper_claims_come_from_its_tables():
    """Table V's four trajectories give -10.9, -15.5, -18.0, -17.2 %: mean -15.4 % (not -14.6 %)."""
    mean, per = table_difference("1")
    t = RMS_TABLES["1"]
    assert per[0] == pytest.approx(100 * (t["reduced"][0] - t["complete"][0]) / t["complete"][0], rel=1e-12)
    assert [round(x, 1) for x in per] == [-10.9, -15.5, -18.0, -17.2]
    assert mean == pytest.approx(-15.40, abs=0.005)
    assert PAPER_CLAIMS["1"][0] == -15.4 and PAPER_CLAIMS["rig"][0] == -57.0
    assert PAPER_CLAIMS["3"][0] == round(table_difference("3")[0], 1) == -15.1
    assert PAPER_CLAIMS["2"][0] == -10.0  # Table VI repeats Table V: the text's number


@pytest.mark.parametrize("low, high, paper, word", [
    (-20.0, -10.0, -15.4, "agrees in size"),
    (-8.0, -2.0, -15.4, "above the paper's"),   # a smaller gain than the paper's
    (-30.0, -20.0, -15.4, "below the paper's"),  # a larger gain
    (-20.0, -10.0, math.nan, ""),               # no value in the paper (Model 3)
    (math.nan, math.nan, -15.4, ""),            # no interval
])
def test_size_verdict(low, high, paper, word):
    assert size_word(low, high, paper) == word


def test_three_comparisons_and_their_sizes():
    rms = {}
    for seed, (d2, d3) in {"0": (-0.15, -0.05), "1": (-0.16, -0.06), "2": (-0.14, -0.04)}.items():
        for t in ("1", "2"):
            rms[("complete", t, seed)] = 1.0
            rms[("reduced", t, seed)] = 1.0 + d2
            rms[("consistent", t, seed)] = 1.0 + d3
    v = verdict("1", rms)
    assert v.word == "confirmed" and v.size == "agrees in size" and v.low < -15.4 < v.high
    v31 = verdict("1", rms, "complete", "consistent")
    assert v31.word == "confirmed" and v31.size == "" and math.isnan(v31.paper)
    assert v31.mean == pytest.approx(-5.0, abs=1e-9)
    v32 = verdict("1", rms, "reduced", "consistent")
    assert v32.word == "refuted" and v32.a == "reduced" and v32.b == "consistent"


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
    # 3 prototypes x 4 trajectories x (3 identified models x 5 seeds + the 3 models with the symmetry
    # ties and 3 references x 1 seed)
    assert len(m.runs) == 3 * 4 * (3 * 5 + 3 + 3)
    jobs = study_jobs(m)
    assert len([j for j in jobs if not j.simplify]) == 15 and len([j for j in jobs if j.simplify]) == 3
    run = next(r for r in m.runs if r.coord("model") == "reduced" and r.coord("seed") == "3")
    model = dict(run.overrides)["fmus.ctrl.parameters.model"]
    assert model == f"file:{tmp_path}/noise1/prototype{run.coord('prototype')}/seed3/reduced.toml"
    # the drives that identified the model run it (one measurement chain); the references have ideal drives
    assert dict(run.overrides)["fmus.plant.parameters.drives"] == \
        f"file:{tmp_path}/noise1/prototype{run.coord('prototype')}/seed3/drives.toml"
    ref = next(r for r in m.runs if r.coord("model") == "true")
    assert "fmus.plant.parameters.drives" not in dict(ref.overrides)
    sweep = load_matrix(noise_sweep_matrix(), variables=variables)
    # 4 noise levels x 3 prototypes x 4 trajectories x 5 seeds, for the three models
    assert len(sweep.runs) == 4 * 3 * 4 * 5 * 3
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
    # Models 1 and 3 for two seeds, Model 2 for the seeds whose loop found a feasible set; the models
    # with the symmetry ties and the three references for seed 0
    import json

    root = out / "identification" / "models"
    has2 = {s: json.loads((root / f"noise1/prototype1/seed{s}/summary.json").read_text())["feasible_found"]
            for s in ("0", "1")}
    simp2 = json.loads((root / "simplify/prototype1/seed0/summary.json").read_text())["feasible_found"]
    expected = ["complete", "complete", "consistent", "consistent", "complete-simp", "consistent-simp",
                "true", "true-linear", "pd"] + ["reduced"] * sum(has2.values()) + ["reduced-simp"] * simp2
    assert sorted(r["model"] for r in rows) == sorted(expected)
    for r in rows:
        assert r["status"] == "ok" and math.isfinite(float(r["rms_error_mm"]))
        if r["model"] in ("complete", "consistent"):
            assert r["ident_seed"] == r["seed"] and int(r["n_parameters"]) == 28
        elif r["model"] == "reduced":
            assert r["ident_seed"] == r["seed"] and 0 < int(r["n_parameters"]) <= 28
        elif r["model"] == "complete-simp":
            assert int(r["n_parameters"]) == 21
        elif r["model"] == "pd":
            assert r["n_parameters"] == "0" and r["ident_seed"] == ""
    for s, found in has2.items():  # no Model 2: no file a controller could take for one
        assert (root / f"noise1/prototype1/seed{s}/reduced.toml").is_file() == found
        assert (root / f"noise1/prototype1/seed{s}/consistent.toml").is_file()
    # each seed identified its own models: different values, same structure
    a = (out / "identification/models/noise1/prototype1/seed0/complete.toml").read_text()
    b = (out / "identification/models/noise1/prototype1/seed1/complete.toml").read_text()
    assert a != b
    with open(out / "verdict.csv") as fh:
        v = list(csv.DictReader(fh))
    # the three comparisons of the prototype
    assert [r["comparison"] for r in v] == ["reduced vs complete", "consistent vs complete", "consistent vs reduced"]
    assert all(r["verdict"] in ("confirmed", "refuted", "inconclusive") for r in v)
    assert v[1]["n_seeds"] == "2" and v[0]["n_seeds"] == str(sum(has2.values()))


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
