"""A small rig study end to end: identification on the rig per seed, the runs, the ablation and the rig's report.

The real `workbench study --rig` (440 runs) is too long for the suite; this runs the same command on a
slice of its matrix: trajectory 1, identification seeds 0 and 1, Model 1 and Model 2 (identified on the
whole rig, and identified again without the current-loop lag), the whole rig and the rig without the lag.
"""

import csv
import math

import pytest

from workbench.cli import main as cli_main

MODELS = ("complete", "reduced", "complete-reid", "reduced-reid")


@pytest.fixture(scope="module")
def rig_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("rig_study")
    code = cli_main(["study", "--rig", "-o", str(out), "--only", "trajectory=1", "--only", "seed=0,1",
                     "--only", "effects=all,lag", "--only", f"model={','.join(MODELS)}", "--progress", "off"])
    return out, code


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_rig_study_runs_and_identifies_per_seed(rig_study):
    out, code = rig_study
    assert code == 0
    rows = _rows(out / "summary.csv")
    # the whole rig: Model 1 and 2 per seed; without the lag: the four models per seed (Model 2 only
    # where the loop found a feasible set)
    import json

    root = out / "identification" / "models"

    def has2(folder, s):
        return json.loads((root / folder / "prototyperig" / f"seed{s}" / "summary.json").read_text())["feasible_found"]

    want = [("all", "complete", s) for s in "01"] + [("all", "reduced", s) for s in "01" if has2("noise1", s)]
    want += [("lag", m, s) for m in ("complete", "complete-reid") for s in "01"]
    want += [("lag", "reduced", s) for s in "01" if has2("noise1", s)]
    want += [("lag", "reduced-reid", s) for s in "01" if has2("rig-off-lag", s)]
    assert sorted((r["effects"], r["model"], r["seed"]) for r in rows) == sorted(want)
    for r in rows:
        assert r["status"] == "ok" and math.isfinite(float(r["rms_error_mm"]))
        assert r["ident_seed"] == r["seed"] and int(r["n_parameters"]) > 0
    # each seed and each ablation value identified its own models on the rig
    models = out / "identification" / "models"
    whole = [(models / "noise1" / "prototyperig" / f"seed{s}" / "complete.toml").read_text() for s in "01"]
    no_lag = (models / "rig-off-lag" / "prototyperig" / "seed0" / "complete.toml").read_text()
    assert whole[0] != whole[1] and no_lag != whole[0]


def test_rig_study_report_agrees_with_its_runs(rig_study):
    out, _ = rig_study
    page = (out / "index.html").read_text()
    for text in ("Table IX", "Section V on the rig", "Effect ablation", "seeds 0, 1", "Path error"):
        assert text in page, text
    assert "The symmetry ties (symmetric legs" not in page  # no identification with them here: no empty table
    rms = {(r["effects"], r["model"], r["seed"]): float(r["rms_error_mm"]) for r in _rows(out / "summary.csv")}
    ablation = _rows(out / "ablation.csv")
    # every cell of the ablation is a run's RMS (the whole rig's re-identified cells are the study's own runs)
    assert len(ablation) == 2 * len(MODELS) * 2
    for a in ablation:
        model = a["model"] if a["effect_off"] != "all" else a["model"].replace("-reid", "")
        assert float(a["rms_mm"]) == pytest.approx(rms[(a["effect_off"], model, a["seed"])], rel=1e-5)
    # a path error (the platform's largest Cartesian error) for the identified models' runs
    paths = _rows(out / "path_error.csv")
    assert {p["model"] for p in paths} >= {"complete", "reduced"}
    assert all(float(p["path_error_mm"]) > 0 for p in paths)
