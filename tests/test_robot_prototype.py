"""Prototype files: the paper's values load; bad files give one line naming file and key."""

import subprocess
import sys

import pytest
from numpy.testing import assert_allclose

from workbench.errors import ModelFileError
from workbench.robot import load_prototype
from workbench.robot.prototype import prototype_path


@pytest.mark.parametrize("n, model", [(1, "linear"), (2, "stribeck"), (3, "stribeck")])
def test_paper_prototypes_load(n, model):
    p = load_prototype(n)
    assert p.friction.model == model
    assert (p.revolute_friction is not None) == (n == 3)
    assert_allclose(p.total_weight, 385.4349, rtol=1e-14)
    assert p.J == (222.75, 222.75, 222.75)
    assert_allclose(p.geometry.rb - p.geometry.rm, (0.54 - 0.52) / 3**0.5)


def _write(tmp_path, old, new):
    text = prototype_path(3).read_text()
    assert old in text
    f = tmp_path / "bad.toml"
    f.write_text(text.replace(old, new, 1))
    return f


@pytest.mark.parametrize(
    "old, new, key, expected",
    [
        ("lr = 0.667", "", "geometry.lr", "missing key"),
        ("mass = 7.46", "mass = -7.46", "bodies.slider.mass", "positive"),
        ("inertia = [0.468, 0.468, 0.929", "inertia = [0.468, -0.468, 0.929", "bodies.platform.inertia", "positive definite"),
        ("inertia = [0.468, 0.468, 0.929", "inertia = [0.1, 0.1, 0.929", "bodies.platform.inertia", "triangle"),
        ('model = "stribeck"', 'model = "lugre"', "friction.model", "one of"),
        ("Fs = [37.5, 35.0, 45.0]", "Fs = [37.5, 35.0]", "friction.Fs", "list of 3"),
        ("stroke = [0.0, 0.5]", "stroke = [0.5, 0.0]", "geometry.stroke", "lower < upper"),
        ("J = [222.75, 222.75, 222.75]", 'J = "heavy"', "actuators.J", "list of 3"),
        ("[bodies.rod]", "[bodies.stick]", "bodies.rod", "missing table"),
    ],
)
def test_bad_prototype_file_names_file_and_key(tmp_path, old, new, key, expected):
    f = _write(tmp_path, old, new)
    with pytest.raises(ModelFileError) as err:
        load_prototype(f)
    msg = str(err.value)
    assert str(f) in msg and key in msg and expected in msg
    assert "\n" not in msg


def test_invalid_toml_and_missing_file(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("[geometry\nlm = 1")
    with pytest.raises(ModelFileError, match="not valid TOML"):
        load_prototype(f)
    with pytest.raises(ModelFileError, match="not found"):
        load_prototype(tmp_path / "nothing.toml")


def test_cli_selfcheck_and_bad_file(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "workbench", "selfcheck", "-p", "1", "--poses", "20"],
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert "weight_error" in ok.stdout and "prototype1" in ok.stdout
    f = _write(tmp_path, "mass = 12.56", "mass = 0.0")
    bad = subprocess.run([sys.executable, "-m", "workbench", "selfcheck", "-p", str(f)], capture_output=True, text=True)
    assert bad.returncode != 0
    assert "Traceback" not in bad.stderr
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "bodies.platform.mass" in lines[0] and str(f) in lines[0]


def test_version():
    out = subprocess.run([sys.executable, "-m", "workbench", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.startswith("workbench ")


def test_data_path_takes_the_users_file_first(tmp_path, monkeypatch):
    """A path that exists is the user's; ``models/...`` or ``scenarios/...`` that does not names the packaged copy."""
    from workbench.robot.prototype import data_dir, data_path

    monkeypatch.chdir(tmp_path)
    packaged = data_path("scenarios/examples/pdplus_prototype3.toml")
    assert packaged == data_dir("scenarios") / "examples" / "pdplus_prototype3.toml" and packaged.is_file()
    assert data_path("models/prototypes/prototype2.toml") == data_dir("models") / "prototypes" / "prototype2.toml"
    own = tmp_path / "scenarios" / "examples" / "pdplus_prototype3.toml"
    own.parent.mkdir(parents=True)
    own.write_text("# the user's own\n")
    assert data_path("scenarios/examples/pdplus_prototype3.toml").resolve() == own
    # neither the user's nor packaged: returned as given, for the loader's "not found"
    assert str(data_path("scenarios/nope.toml")) == "scenarios/nope.toml"
    assert str(data_path("elsewhere/x.toml")) == "elsewhere/x.toml"
