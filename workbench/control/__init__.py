"""Controllers of the 3-PRS: control laws (PD, PD+, computed torque), model evaluation and gain design.

numpy only (python-control is imported inside the gain-design functions);
no fmpy, no Exudyn. Import the submodules: ``workbench.control.spec`` (the
frozen :class:`~workbench.control.spec.ControllerSpec`),
``.evaluation`` (fast single-sample model forces with warm-started forward
kinematics), ``.controller`` (the stateful :class:`~workbench.control.controller.Controller`),
``.gains`` (gain design and loop margins with python-control) and
``.configure`` (a controller from FMU-style parameters).
"""

__all__: list[str] = []
