"""FastRealMixin: planned get/set of Real variables behaves like pythonfmu's own get_real/set_real."""

import pytest

import pythonfmu  # noqa: F401  (a required dependency: a broken install fails, it does not skip)

from workbench.fmu.controller_slave import Controller3PRS
from workbench.fmu.trajectory_slave import Trajectory
from workbench.robot import load_prototype


def _vr(slave, name):
    return next(v.value_reference for v in slave.vars.values() if v.name == name)


def _stepping(slave):
    """The slave as after initialisation (its outputs are no longer recomputed on a read)."""
    slave._before_exit = False
    return slave


def test_inputs_by_item_assignment_and_outputs_by_index():
    c = _stepping(Controller3PRS(instance_name="ctrl", resources="/tmp", visible=False))
    names = [f"{p}{i}" for p in ("q", "dq", "qd", "dqd", "ddqd") for i in (1, 2, 3)]
    vrs = [_vr(c, n) for n in names]
    values = [0.1 * k for k in range(15)]
    c.set_real(vrs, values)
    assert c._u == values  # the planned path wrote into the input list
    assert c.get_real(vrs) == values  # read back through the bound getters
    # the same list again, reversed: another plan, same meaning
    c.set_real(vrs[::-1], values)
    assert c._u == values[::-1]
    c._tau[:] = [1.0, 2.0, 3.0]
    tau_vrs = [_vr(c, f"tau{i}") for i in (3, 1, 2)]
    assert c.get_real(tau_vrs) == [3.0, 1.0, 2.0]
    # a list mixing kept outputs and other Reals goes through the getters
    assert c.get_real([tau_vrs[0], _vr(c, "Kp1")]) == [3.0, 2.5e5]


def test_consecutive_value_references_copy_a_slice():
    """In declaration order the kept inputs/outputs are one slice: same values, list length kept."""
    c = _stepping(Controller3PRS(instance_name="ctrl", resources="/tmp", visible=False))
    store, index = c._real_store
    in_order = sorted(index, key=index.get)
    part = in_order[3:9]  # six consecutive inputs from the fourth on
    c.set_real(part, [float(k) for k in range(6)])
    assert isinstance(c._set_plans[tuple(part)][1], slice)
    assert len(c._u) == len(index) and c._u[3:9] == [float(k) for k in range(6)]
    home = load_prototype(1).geometry.home  # the inputs' start values: at rest at home
    assert c._u[:3] == [home] * 3 and all(v == 0.0 for v in c._u[9:])
    c._tau[:] = [4.0, 5.0, 6.0]
    outs, out_index = c._real_outputs
    tau_in_order = sorted(out_index, key=out_index.get)
    got = c.get_real(tau_in_order)
    assert got == [4.0, 5.0, 6.0] and got is not c._tau  # a copy, not the slave's own list
    assert c.get_real([]) == [] and c.set_real([], []) is None  # no value references: nothing to do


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


def test_lazy_outputs_are_refreshed_only_when_read():
    """The plant slave's pose (lazy) is computed on a read that includes it, not on reads of q, dq."""
    import exudyn  # noqa: F401  (required: fails, never skips)
    from workbench.fmu.plant_slave import Plant3PRS

    s = Plant3PRS(instance_name="plant", resources="/tmp", visible=False)
    s.prototype = "1"
    s.exit_initialization_mode()
    s.set_real([_vr(s, f"tau{i}") for i in (1, 2, 3)], [130.0, 125.0, 128.0])
    assert s.do_step(0.0, 1e-3)
    q_vrs = [_vr(s, n) for n in ("q1", "q2", "q3", "dq1", "dq2", "dq3")]
    assert s.get_real(q_vrs) == list(s._plant.slider_states())
    assert s._pose_stale  # reading the sliders left the pose alone
    mixed = [_vr(s, "q1"), _vr(s, "z"), _vr(s, "yaw")]
    pose = s._plant.pose()
    assert s.get_real(mixed) == [s._plant.slider_states()[0], pose[2], pose[5]]
    assert not s._pose_stale
    s.terminate()
