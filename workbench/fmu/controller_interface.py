"""The one interface of both controller exports (portable and native): variables, order, starts, units.

:func:`controller_interface` gives the variables, value references, start
values, units and parameters that :mod:`workbench.fmu.portable_export` and
:mod:`workbench.fmu.native_export` both write, so that one replaces the
other in a scenario or an SSP; :data:`BASE_UNITS` are the FMI 2 base-unit
exponents of those units, :func:`column_unit` the unit of a model parameter.
"""

from __future__ import annotations

__all__ = ["BASE_UNITS", "CONTROLLER_INPUTS", "column_unit", "controller_interface"]

_INERTIA_UNITS = ("kg", "kg.m", "kg.m", "kg.m", "kg.m2", "kg.m2", "kg.m2", "kg.m2", "kg.m2", "kg.m2")


def column_unit(column: str) -> str:
    """SI unit (FMI unit name) of a regressor column's parameter (``m1`` -> ``kg``, ``Fv2`` -> ``N.s/m``)."""
    if column.startswith("Fc"):
        return "N"
    if column.startswith("Fv"):
        return "N.s/m"
    if column.startswith("J"):
        return "kg"
    for k, prefix in enumerate(("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")):
        if column[: len(prefix)] == prefix and column[len(prefix):].isdigit():
            return _INERTIA_UNITS[k]
    raise ValueError(f"unknown regressor column {column!r}")


#: FMI 2 BaseUnit exponents of every unit the controller exports use.
BASE_UNITS = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1}, "kg": {"kg": 1}, "kg.m": {"kg": 1, "m": 1},
    "kg.m2": {"kg": 1, "m": 2}, "1/s2": {"s": -2}, "1/s": {"s": -1}, "s": {"s": 1},
}

_INPUT_TEXT = {
    "qd": ("m", "reference position of slider {i} (m)"),
    "dqd": ("m/s", "reference velocity of slider {i} (m/s)"),
    "ddqd": ("m/s2", "reference acceleration of slider {i} (m/s2)"),
    "q": ("m", "measured position of slider {i} (m)"),
    "dq": ("m/s", "measured velocity of slider {i} (m/s)"),
}


#: The inputs of both controller exports, in value-reference order (0..14), then tau1..3 (15..17).
CONTROLLER_INPUTS = ("q", "dq", "qd", "dqd", "ddqd")


def controller_interface(spec, geometry) -> dict:
    """The one interface of both controller exports (portable and native): variables, order, starts, units.

    Value references, in this order: the inputs ``q, dq, qd, dqd, ddqd``
    (joints 1..3 each; 0..14), the outputs ``tau1..3`` (15..17), the Real
    parameters in the order of ``parameters`` (18..), then the String
    parameters ``variant`` and ``friction_compensation``.

    Parameters
    ----------
    spec : ControllerSpec
    geometry : Geometry

    Returns
    -------
    dict
        ``variant``, ``variants`` (what the ``variant`` parameter accepts),
        ``friction``, ``parameters`` (name, value, unit, description; the
        gains, the geometry, the smoothing velocity and the model's values
        ``theta_<key>``), ``input_starts`` (the level home pose at rest),
        ``input_descriptions``, ``units`` (every Real's unit) and
        ``friction_columns`` (names of the model parameters of friction columns).
    """
    from workbench.control.spec import VARIANTS
    from workbench.robot import dynamics as dyn
    from workbench.robot.dynamic_model import format_combination

    model = spec.model
    g = geometry
    gain_unit = ("1/s2", "1/s") if spec.variant == "computed_torque" else ("N/m", "N.s/m")
    params = []
    for i in (1, 2, 3):
        params.append({"name": f"Kp{i}", "value": float(spec.kp[i - 1]), "unit": gain_unit[0],
                       "description": f"proportional gain of joint {i} ({gain_unit[0]}), > 0"})
    for i in (1, 2, 3):
        params.append({"name": f"Kd{i}", "value": float(spec.kd[i - 1]), "unit": gain_unit[1],
                       "description": f"derivative gain of joint {i} ({gain_unit[1]}), > 0"})
    params += [
        {"name": "lb", "value": float(g.lb), "unit": "m", "description": "side of the base triangle of rails (m)"},
        {"name": "lm", "value": float(g.lm), "unit": "m", "description": "side of the platform's joint triangle (m)"},
        {"name": "lr", "value": float(g.lr), "unit": "m", "description": "rod length (m)"},
        {"name": "stroke_min", "value": float(g.stroke[0]), "unit": "m",
         "description": "lower end of the sliders' stroke (m): forward kinematics refuses q below it"},
        {"name": "stroke_max", "value": float(g.stroke[1]), "unit": "m",
         "description": "upper end of the sliders' stroke (m): forward kinematics refuses q above it"},
        {"name": "gravity", "value": float(g.gravity), "unit": "m/s2", "description": "gravity along -z (m/s2)"},
        {"name": "smoothing_velocity",
         "value": float(model.smoothing_velocity) if model is not None else 1e-3, "unit": "m/s",
         "description": "regularisation of sign(dq) in the Coulomb friction columns (m/s)"},
    ]
    friction_columns = []
    if model is not None:
        first_friction = dyn.FRICTION_SLICE.start
        for key, col, val, comb in zip(model.keys, model.columns, model.values, model.combinations):
            unit = column_unit(col)
            params.append({"name": f"theta_{key}", "value": float(val), "unit": unit,
                           "description": f"{model.kind} model parameter {key} = {format_combination(comb)} "
                                          f"({unit}), multiplies regressor column {col}"})
            if dyn.PARAMETER_NAMES.index(col) >= first_friction:
                friction_columns.append(f"theta_{key}")
    return {
        "variant": spec.variant,
        "variants": ["pd"] if model is None else list(VARIANTS),
        "friction": spec.friction,
        "parameters": params,
        "friction_columns": friction_columns,
        "input_descriptions": {k: _INPUT_TEXT[k][1] for k in CONTROLLER_INPUTS},
        # a valid pose (the level home pose) at rest by default, so that the FMU initialises as it is
        "input_starts": {"q": float(g.home), "dq": 0.0, "qd": float(g.home), "dqd": 0.0, "ddqd": 0.0},
        "units": {**{f"{k}{i}": _INPUT_TEXT[k][0] for k in CONTROLLER_INPUTS for i in (1, 2, 3)},
                  **{f"tau{i}": "N" for i in (1, 2, 3)},
                  **{p["name"]: p["unit"] for p in params}},
    }
