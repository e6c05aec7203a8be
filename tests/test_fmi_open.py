"""The FMI import layer picks the implementation of the FMU's FMI version.

(Which packages the FMI layer and the master may import is the one layer rule of tests/test_layers.py.)
"""

from __future__ import annotations

from cosim_testfmus import build_c_fmu
from cosim_testfmus3 import build_fmi3_fmu
from workbench.fmi import open_instance, read_model
from workbench.fmi.fmi2 import FMI2Instance
from workbench.fmi.fmi3 import FMI3Instance


def test_open_instance_picks_the_fmi_version_of_the_model(tmp_path):
    two, three = read_model(build_c_fmu("CGain", tmp_path)), read_model(build_fmi3_fmu(tmp_path))
    assert (two.fmi_version, three.fmi_version) == ("2.0", "3.0")
    assert type(open_instance(two, "g")) is FMI2Instance
    assert type(open_instance(three, "d")) is FMI3Instance
