"""The prototype drawn in 3D: rails, sliders, rods and platform as matplotlib artists that a pose updates in place.

One drawing for the still picture (the study's Fig. 4 analogue,
:func:`workbench.study.paper_figures.figure_prototype`) and for the animation of a
run (:mod:`workbench.batch.animation`): :class:`RobotDrawing` makes the
artists once on a 3D axes and :meth:`RobotDrawing.set_pose` moves them to a
configuration of the forward kinematics, without making new artists (so an
animation can redraw only what moves).
"""

from __future__ import annotations

import numpy as np

__all__ = ["CENTRE_COLOUR", "RobotDrawing", "scene_limits"]

#: Colour of the platform-centre marker: a colour nothing else in the picture has, so that the marker can be
#: found in a rendered frame (the animation's tests locate it to check the drawn pose).
CENTRE_COLOUR = "#ff00ff"


def scene_limits(geometry, z_top: float | None = None) -> tuple[tuple[float, float], ...]:
    """x, y, z limits (m) of a view that holds the whole mechanism: the rails' circle and their stroke up to ``z_top``."""
    lo, hi = geometry.stroke
    r = geometry.rb * 1.12
    top = max(hi + 0.05, z_top if z_top is not None else hi + geometry.lr)
    return (-r, r), (-r, r), (lo - 0.05, top + 0.03)


class RobotDrawing:
    """The 3-PRS on a 3D axes: rails (still), sliders, rods, platform, its spherical joints and its centre.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.Axes3D
    geometry : Geometry
        The prototype's geometry (rails at ``rb``, stroke, rod length).
    labels : bool
        Label the artists for a legend.

    Attributes
    ----------
    moving : list
        The artists a pose moves (sliders, rods, platform outline and fill, joints, centre), in drawing order.
    centre : Line3D
        The platform centre's marker (the joint triangle's centroid, the platform's x, y, z).
    """

    def __init__(self, ax, geometry, labels: bool = True):
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        from workbench.robot.geometry import radial_axes

        self.ax = ax
        self.geometry = geometry
        self._base = geometry.rb * radial_axes()
        lo, hi = geometry.stroke
        lab = (lambda text: text) if labels else (lambda text: None)
        self.rails = []
        for i, b in enumerate(self._base):
            (rail,) = ax.plot(*np.column_stack([b + [0, 0, lo - 0.05], b + [0, 0, hi + 0.05]]), color="0.35", lw=4,
                              solid_capstyle="butt", label=lab("rails") if i == 0 else None)
            self.rails.append(rail)
        nan3 = np.full(3, np.nan)
        (self.sliders,) = ax.plot(nan3, nan3, nan3, ls="none", marker="s", ms=11, color="tab:blue",
                                  label=lab("sliders"))
        self.rods = [ax.plot(nan3[:2], nan3[:2], nan3[:2], color="tab:orange", lw=3,
                             label=lab("rods") if i == 0 else None)[0] for i in range(3)]
        self.fill = Poly3DCollection([np.zeros((3, 3))], alpha=0.35, facecolor="tab:green", label=lab("platform"))
        ax.add_collection3d(self.fill)
        (self.outline,) = ax.plot(np.zeros(4), np.zeros(4), np.zeros(4), color="tab:green", lw=2)
        (self.joints,) = ax.plot(nan3, nan3, nan3, ls="none", marker="o", ms=5, color="k",
                                 label=lab("spherical joints"))
        (self.centre,) = ax.plot([np.nan], [np.nan], [np.nan], ls="none", marker="o", ms=6, mew=0,
                                 color=CENTRE_COLOUR, label=lab("platform centre"))
        self.moving = [self.fill, *self.rods, self.sliders, self.outline, self.joints, self.centre]

    def set_view(self, z_top: float) -> None:
        """Fix the axes' limits to the whole mechanism up to height ``z_top`` (m), at equal scale on x, y and z."""
        lims = scene_limits(self.geometry, z_top)
        self.ax.set_xlim(*lims[0])
        self.ax.set_ylim(*lims[1])
        self.ax.set_zlim(*lims[2])
        self.ax.set_box_aspect([hi - lo for lo, hi in lims])

    def set_pose(self, config, k: int = 0) -> None:
        """Move the artists to pose ``k`` of a :class:`~workbench.robot.kinematics.Configuration`."""
        q = config.q[k]
        s = config.joints[k]
        b = self._base + np.outer(q, [0.0, 0.0, 1.0])
        self.sliders.set_data_3d(b[:, 0], b[:, 1], b[:, 2])
        for i, rod in enumerate(self.rods):
            rod.set_data_3d([b[i, 0], s[i, 0]], [b[i, 1], s[i, 1]], [b[i, 2], s[i, 2]])
        self.fill.set_verts([s])
        tri = np.vstack([s, s[:1]])
        self.outline.set_data_3d(tri[:, 0], tri[:, 1], tri[:, 2])
        self.joints.set_data_3d(s[:, 0], s[:, 1], s[:, 2])
        c = config.centroid[k]
        self.centre.set_data_3d([c[0]], [c[1]], [c[2]])
