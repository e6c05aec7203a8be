"""The robot model of the 3-PRS in numpy: prototypes, kinematics, dynamics, friction.

Nothing here imports Exudyn or fmpy. Import the submodules directly:
``workbench.robot.prototype``, ``.kinematics``, ``.dynamics``, ``.friction``.
"""

from workbench.robot.prototype import Prototype, load_prototype

__all__ = ["Prototype", "load_prototype"]
