"""Model files: the covariance of an identified model, written and read back, and refused with one line when bad."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from workbench.errors import ModelFileError
from workbench.robot import load_prototype
from workbench.robot.dynamic_model import MODEL_KINDS, load_model, save_model, true_model


@pytest.fixture(scope="module")
def small():
    m = true_model(load_prototype(1))
    keep = slice(0, 4)
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 4))
    cov = a @ a.T + 4 * np.eye(4)
    return replace(m, name="small", kind="consistent", keys=m.keys[keep], columns=m.columns[keep],
                   values=m.values[keep] + 1.0, std=np.sqrt(np.diag(cov)), combinations=m.combinations[keep],
                   covariance=cov)


def test_covariance_round_trip_exact(small, tmp_path):
    assert "consistent" in MODEL_KINDS
    path = save_model(small, tmp_path / "m.toml", header="a header")
    text = path.read_text()
    assert text.index("covariance = [") < text.index("[provenance]")  # a top-level key, before the tables
    back = load_model(path)
    assert back.kind == "consistent" and back.keys == small.keys
    assert_array_equal(back.covariance, small.covariance)  # repr floats: bit for bit
    assert_array_equal(back.values, small.values)


def test_no_covariance_is_none(small, tmp_path):
    back = load_model(save_model(replace(small, covariance=None), tmp_path / "m.toml"))
    assert back.covariance is None


@pytest.mark.parametrize("cov, text", [
    ("[[1.0, 0.0], [0.0, 1.0]]", "an array of 4 rows of 4 numbers"),
    ("[[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]", "an array of 4 rows of 4 numbers"),
    ("[[1.0, 2.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]", "symmetric"),
    ("[[1.0, 0.0, 0.0, 0.0], [0.0, nan, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]", "finite numbers, got NaN"),
    ("[[1.0, 0.0, 0.0, 0.0], [0.0, \"x\", 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]", "an array of 4 rows of 4 numbers"),
    ("3.0", "an array of 4 rows of 4 numbers"),
])
def test_bad_covariance_is_one_line(small, tmp_path, cov, text):
    path = save_model(replace(small, covariance=None), tmp_path / "m.toml")
    lines = path.read_text().splitlines()
    at = lines.index("[provenance]")
    path.write_text("\n".join(lines[:at] + [f"covariance = {cov}"] + lines[at:]) + "\n")
    with pytest.raises(ModelFileError, match=text) as err:
        load_model(path)
    msg = str(err.value)
    assert "\n" not in msg and f"{path}: covariance:" in msg
