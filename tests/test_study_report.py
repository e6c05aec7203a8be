"""The study report's pieces: why our errors differ from the paper's, figures at their size, what a run is."""

import math
from types import SimpleNamespace

import pytest

from workbench.study.paper_figures import describe_run, fig8
from workbench.study.identified import IdentificationSummary
from workbench.study.page import img
from workbench.study.paper_data import RMS_TABLES
from workbench.study.paper_gap import FACTOR, FLOOR, paper_gap_section, paper_gaps


def _rms(p: str, ours: float, true: float, true_linear: float, t: str = "3") -> dict:
    paper = RMS_TABLES[p]
    out = {}
    for seed in ("0", "1"):
        out[(p, "1", "complete", t, seed)] = ours * paper["complete"][int(t) - 1]
        out[(p, "1", "reduced", t, seed)] = ours * paper["reduced"][int(t) - 1]
        out[(p, "1", "true", t, seed)] = true * ours * paper["reduced"][int(t) - 1]
        out[(p, "1", "true-linear", t, seed)] = true_linear * ours * paper["reduced"][int(t) - 1]
    return out


@pytest.mark.parametrize("true, true_linear, cause", [
    (0.95, 0.97, "plant and trajectory"),   # the perfect model tracks nearly as badly: the floor is the plant's
    (0.30, 0.90, "model class"),            # only the model class's reference comes close
    (0.30, 0.40, "estimates"),              # neither: the identified values
])
def test_paper_gaps_name_the_cause_from_the_references(true, true_linear, cause):
    gaps = paper_gaps(_rms("2", 3.0, true, true_linear), ["2"])
    assert [(g.prototype, g.trajectory, g.cause) for g in gaps] == [("2", "3", cause)]
    g = gaps[0]
    assert g.ours["complete"] == pytest.approx(3.0 * RMS_TABLES["2"]["complete"][2], rel=1e-12)
    text = paper_gap_section(_rms("2", 3.0, true, true_linear), ["2"])
    # the numbers are the data's: our mean and the true model's mean in the table, the factors in the sentence
    assert f">{g.ours['complete']:.3g}<" in text and f">{g.true:.3g}<" in text
    if cause == "estimates":
        assert f"factor {min(g.ours.values()) / g.true_linear:.2g} over" in text


def test_ours_below_the_paper_is_the_lower_floor():
    # ours at a third of the paper's, the perfect model at 0.9 of ours: the floor, not the identification
    gaps = paper_gaps(_rms("1", 1 / 3, 0.9, 0.9), ["1"])
    assert [g.cause for g in gaps] == ["lower floor"]
    assert "lower floor" in paper_gap_section(_rms("1", 1 / 3, 0.9, 0.9), ["1"])


def test_no_sentence_within_the_factor():
    assert paper_gaps(_rms("3", 0.9 * FACTOR, 0.9, 0.9), ["3"]) == []
    assert paper_gap_section(_rms("3", 0.9 * FACTOR, 0.9, 0.9), ["3"]) == ""
    assert FLOOR < 1


def test_missing_references_say_so():
    rms = {k: v for k, v in _rms("1", 3.0, 0.9, 0.9).items() if k[2] in ("complete", "reduced")}
    assert [g.cause for g in paper_gaps(rms, ["1"])] == [""]
    assert "missing" in paper_gap_section(rms, ["1"])


def test_figure_shown_at_its_size(tmp_path):
    from workbench.batch.run_figures import png_bytes, pyplot

    fig = pyplot().figure(figsize=(4, 3))
    png = png_bytes(fig, dpi=200)
    width = int.from_bytes(png[16:20], "big")
    html = img(png, "a figure", "a.png", tmp_path, scale=2)
    assert f"width: {width / 2:.0f}px" in html and (tmp_path / "a.png").read_bytes() == png
    assert "style=" not in img(png, "a figure", "b.png", tmp_path)


def test_describe_run_says_what_the_run_is():
    run = SimpleNamespace(coords={"prototype": "3", "model": "complete", "trajectory": "2", "seed": "4"}, run_id="x17")
    text = describe_run(run)
    assert "Prototype 3" in text and "trajectory 2" in text and "seed 4" in text and "Model 1" in text
    assert "x17" not in text


def test_fig8_draws_a_path_from_28(tmp_path):
    sizes = list(range(28, 0, -1))
    idents = [IdentificationSummary(p, 0, "1", False, 28, 17, [], True, "", False, {}, [0.03, 0.03], [1.0, 1.0], 1.0,
                                    sizes, [0.03 + 0.5 * math.exp(-(s - 1) / 3) for s in sizes]) for p in ("1", "2")]
    png, caption = fig8(idents, ["1", "2"])
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and "28 parameters" in caption and "seed 0" in caption
    assert fig8([], ["1"])[0] is None
