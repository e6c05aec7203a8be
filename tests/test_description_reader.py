"""The one-pass model description reader gives what fmpy's reader gives: the same checks, the same model info."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_model_description

from cosim_testfmus import build_test_fmus
from validate_testfmus import build_validate_fmus
from workbench.fmi.description_reader import read_description
from workbench.fmi.model_description import model_from_description


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = dict(build_test_fmus(tmp_path_factory.mktemp("fmus")))
    out.update(build_validate_fmus(tmp_path_factory.mktemp("third_party")))
    return out


def _edited(src: Path, out: Path, *edits: tuple[str, str]) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                for old, new in edits:
                    assert old in text, old
                    text = text.replace(old, new, 1)
                data = text.encode()
            zout.writestr(item, data)
    return out


def _same(path: Path) -> None:
    """Both readers raise the same error, or give descriptions on which fmpy's checks and the model info agree."""
    try:
        ref = read_model_description(str(path), validate=False)
    except Exception as exc:  # noqa: BLE001 - fmpy raises plain exceptions; ours must raise the same
        with pytest.raises(type(exc)) as got:
            read_description(path)
        assert str(got.value) == str(exc)
        return
    light = read_description(path)
    assert (validate_model_description(light, True, True) == validate_model_description(ref, True, True))
    if ref.coSimulation is not None:
        assert model_from_description(path, light) == model_from_description(path, ref)
    for attr in ("fmiVersion", "modelName", "guid", "numberOfContinuousStates", "numberOfEventIndicators",
                 "variableNamingConvention"):
        assert getattr(light, attr) == getattr(ref, attr), attr
    assert [c.name for c in light.logCategories] == [c.name for c in ref.logCategories]
    assert [(u.variable.name, None if u.dependencies is None else [d.name for d in u.dependencies],
             u.dependenciesKind, u.sourceline) for u in light.outputs + light.initialUnknowns + light.derivatives] \
        == [(u.variable.name, None if u.dependencies is None else [d.name for d in u.dependencies],
             u.dependenciesKind, u.sourceline) for u in ref.outputs + ref.initialUnknowns + ref.derivatives]
    for a, b in zip(light.modelVariables, ref.modelVariables, strict=True):
        for f in ("name", "valueReference", "type", "causality", "variability", "initial", "start", "unit",
                  "displayUnit", "sourceline", "description", "shape"):
            assert getattr(a, f) == getattr(b, f), (a.name, f)
        assert (a.alias is None) == (b.alias is None)
        assert (a.derivative.name if a.derivative is not None else None) == \
            (b.derivative.name if b.derivative is not None else None)


@pytest.mark.parametrize("name", ["PyDahlquist", "PyGain", "CDahlquist", "C2Ball", "C3Stair"])
def test_clean_fmus_read_alike(name, fmus):
    _same(fmus[name])


# edits that fmpy's checks or its reader flag (on the FMI 2 ball and the FMI 3 stair)
_BALL_EDITS = [
    ('name="v"', 'name="h"'),  # a duplicate name
    ('initial="approx">', 'initial="exact">'),  # an output made exact
    ('causality="output" variability="continuous"', 'causality="output" variability="fixed"'),  # an illegal combination
    ('unit="m"', 'unit="furlong"'),  # an undefined unit
    ('<Real start="1" unit="m"/>', '<Real start="1" unit="m" declaredType="nope"/>'),  # an undefined type
    ('<Real start="1" unit="m"/>', '<Real start="1" unit="m" derivative="99"/>'),  # a derivative out of range
]
_STAIR_EDITS = [
    ('name="level" valueReference="4"', 'name="level" valueReference="5"'),  # a shared value reference
    ('initial="exact" start="0"/>', 'initial="exact"/>'),  # an exact output without a start value
    ('<Float64 name="level" valueReference="4" causality="output" variability="discrete" initial="calculated"/>',
     '<Float64 name="level" valueReference="4" causality="output" variability="discrete" initial="calculated">'
     '<Alias name="level_alias" description="the level again"/></Float64>'),  # an alias
    ('name="level"', 'name="le\tvel"'),  # a tab in a flat name
]


def test_unreadable_xml_reads_alike(fmus, tmp_path):
    _same(_edited(fmus["C2Ball"], tmp_path / "x.fmu", ('fmiVersion="2.0"', 'fmiVersion="2.0" fmiVersion="2.0"')))


@pytest.mark.parametrize("base, edit", [("C2Ball", e) for e in _BALL_EDITS] + [("C3Stair", e) for e in _STAIR_EDITS])
def test_broken_fmus_read_alike(base, edit, fmus, tmp_path):
    text = zipfile.ZipFile(fmus[base]).read("modelDescription.xml").decode()
    if edit[0] not in text:
        pytest.fail(f"the edit's text is not in {base}'s model description: {edit[0]!r}")
    _same(_edited(fmus[base], tmp_path / "e.fmu", edit))


def test_structured_names_read_alike(fmus, tmp_path):
    # fmpy's name grammar (lark) runs on the light variables too: a name that is not structured is named
    fmu = _edited(fmus["C2Ball"], tmp_path / "s.fmu", ('variableNamingConvention="flat"',
                                                       'variableNamingConvention="structured"'),
                  ('name="v"', 'name="1v"'))
    _same(fmu)
    problems = validate_model_description(read_description(fmu), True, True)
    assert any('"1v"' in p and "structured" in p for p in problems), problems
