"""FastRealMixin: planned get/set of Real variables behaves like pythonfmu's own get_real/set_real.

The reference is pythonfmu's own path, :meth:`pythonfmu.Fmi2Slave.get_real` and
``set_real`` called on the same slave: every planned read or write (kept-list
slices, kept-list indices, bound getters and setters, in any order of value
references) must give exactly the same floats (compared exactly: both paths
copy the same Python floats, no arithmetic).
"""

import pytest

import pythonfmu  # noqa: F401  (a required dependency: a broken install fails, it does not skip)
from pythonfmu import Fmi2Slave

from workbench.fmu.controller_slave import Controller3PRS
from workbench.fmu.trajectory_slave import Trajectory
from workbench.robot import load_prototype

INPUTS = [f"{p}{i}" for p in ("q", "dq", "qd", "dqd", "ddqd") for i in (1, 2, 3)]


def _vr(slave, name):
    return next(v.value_reference for v in slave.vars.values() if v.name == name)


def _controller():
    c = Controller3PRS(instance_name="ctrl", resources="/tmp", visible=False)
    c.exit_initialization_mode()
    return c


def test_inputs_set_through_the_plans_read_back_through_pythonfmu():
    c = _controller()
    vrs = [_vr(c, n) for n in INPUTS]
    values = [0.1 * k for k in range(15)]
    c.set_real(vrs, values)
    assert Fmi2Slave.get_real(c, vrs) == values
    assert c.get_real(vrs) == values
    c.set_real(vrs[::-1], values)  # the same list reversed: another plan, same meaning
    assert Fmi2Slave.get_real(c, vrs[::-1]) == values
    assert c.get_real([]) == [] and c.set_real([], []) is None  # no value references: nothing to do


def test_consecutive_inputs_set_a_slice_and_leave_the_others():
    c = _controller()
    vrs = sorted(_vr(c, n) for n in INPUTS)
    before = Fmi2Slave.get_real(c, vrs)
    home = load_prototype(1).geometry.home  # the inputs' start values: at rest at home
    assert before[:3] == [home] * 3 and all(v == 0.0 for v in before[9:])
    part = vrs[3:9]  # six consecutive inputs from the fourth on
    c.set_real(part, [float(k) for k in range(6)])
    assert Fmi2Slave.get_real(c, vrs) == before[:3] + [float(k) for k in range(6)] + before[9:]


def test_outputs_read_through_the_plans_equal_pythonfmus_in_any_order():
    c = _controller()
    c.set_real([_vr(c, n) for n in INPUTS], [0.01 * k for k in range(15)])
    assert c.do_step(0.0, 1e-3)
    taus = [_vr(c, f"tau{i}") for i in (1, 2, 3)]
    for order in (taus, taus[::-1], [taus[2], taus[0], taus[1]], [taus[0], _vr(c, "Kp1")]):
        assert c.get_real(order) == Fmi2Slave.get_real(c, order)
    got = c.get_real(taus)
    got[0] = -1.0  # a copy, not the slave's own list
    assert c.get_real(taus) == Fmi2Slave.get_real(c, taus)


def test_non_real_variables_keep_pythonfmus_errors():
    t = Trajectory(instance_name="traj", resources="/tmp", visible=False)
    t.exit_initialization_mode()
    string_vr = _vr(t, "trajectory_file")
    with pytest.raises(TypeError, match="not of type Real"):
        t.get_real([string_vr])
    with pytest.raises(TypeError, match="not of type Real"):
        t.set_real([string_vr], [1.0])
    outs = [_vr(t, f"qd{i}") for i in (1, 2, 3)]
    home = t.get_real(outs)
    assert home[0] == home[1] == home[2] > 0.0  # standing still at the home pose


def test_lazy_outputs_are_current_when_read():
    """The plant slave's pose (computed only when read) is current in a read that mixes it with the sliders."""
    from workbench.fmu.plant_slave import Plant3PRS
    from workbench.plant.exudyn_import import load_exudyn

    load_exudyn()  # required: fails, never skips

    s = Plant3PRS(instance_name="plant", resources="/tmp", visible=False)
    s.prototype = "1"
    s.exit_initialization_mode()
    s.set_real([_vr(s, f"tau{i}") for i in (1, 2, 3)], [130.0, 125.0, 128.0])
    q_vrs = [_vr(s, n) for n in ("q1", "q2", "q3", "dq1", "dq2", "dq3")]
    mixed = [_vr(s, "q1"), _vr(s, "z"), _vr(s, "yaw")]
    for t in (0.0, 1e-3):
        assert s.do_step(t, 1e-3)
        assert s.get_real(q_vrs) == Fmi2Slave.get_real(s, q_vrs)  # the sliders alone first
        assert s.get_real(mixed) == Fmi2Slave.get_real(s, mixed)  # then the pose, after a step
    s.terminate()
