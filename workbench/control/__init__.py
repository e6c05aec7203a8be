"""Controllers of the 3-PRS: control laws (PD, PD+, computed torque), model evaluation and gain design.

numpy only (python-control is imported inside the gain-design functions);
no fmpy, no Exudyn. Import the submodules: ``workbench.control.laws`` (the
control laws, written once for every number type), ``.spec`` (the frozen
description :class:`~workbench.control.spec.ControllerSpec`), ``.controller``
(the :class:`~workbench.control.controller.Controller` prepared from it, with
its running state), ``.evaluation`` (fast single-sample model forces with
warm-started forward kinematics) and ``.gains`` (gain design and loop margins
with python-control).
"""

__all__: list[str] = []
