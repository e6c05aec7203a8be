"""The virtual prototype as a steppable plant: reset to a pose, apply forces, advance by h.

A :class:`Plant` holds an immutable :class:`~workbench.robot.prototype.Prototype`
and :class:`~workbench.plant.options.PlantOptions` (what to simulate and how)
apart from the running Exudyn instance it creates on :meth:`Plant.reset`: the
model (:func:`~workbench.plant.multibody.build_model`) and its solver
(:func:`~workbench.plant.solver.implicit_solver`). Stepping is incremental, as
co-simulation needs: each :meth:`Plant.step` sets the actuator forces, moves
the solver's end time to ``t + h`` and calls ``SolveSteps``, which takes
internal steps of ``options.internal_step`` (the last one shortened when ``h``
is no multiple of it). The actuator forces are held constant over a
communication step (zero-order hold).

Cost (Prototype 3, 1 ms step, PD-driven so that the forces change every
step): about 0.6 million instructions (valgrind's count, the same on every
run), of which ~85 % in Exudyn's solver (about 3.1 Newton iterations per
step, each one residual and constraint evaluation plus a solve with the kept
factorisation, and a Jacobian with its factorisation, Eigen's dense LU, every
~8 steps) and the
rest in Python and its calls into Exudyn (the actuator force update, the
Jacobian-policy callback, reading the state, checks). :meth:`Plant.advance`
is the lean step for callers that read only some outputs (the plant FMU);
:meth:`Plant.step` also builds :class:`~workbench.plant.outputs.PlantOutputs`.
``bench/plant.py`` times it, ``bench/instructions.py`` counts its instructions.

Threads: a Plant may be built and stepped from any thread, including a
host's own (non-Python) worker threads calling into an FMU, with nothing
imported beforehand. :func:`~workbench.plant.exudyn_import.load_exudyn` makes
that so; see there why the first import of Exudyn needs care.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from workbench.errors import WorkspaceError
from workbench.plant.plant_errors import PlantError, PlantInputError, PlantSolverError
from workbench.plant.exudyn_import import load_exudyn
from workbench.plant.options import PlantOptions
from workbench.plant.outputs import BodyStates, PlantOutputs
from workbench.robot import geometry as geo
from workbench.robot import kinematics as kin
from workbench.robot.prototype import Prototype

__all__ = ["Plant", "MIN_STEP_FRACTION"]

#: The shortest step the solver is given, as a fraction of the internal step (1e-6 s at 1 ms): a
#: communication step that would leave it less (zero, 1e-13 s) advances the plant's clock only and
#: is integrated with the next step. Measured on Prototype 3 at rest-like speeds: Exudyn's Newton
#: iteration fails erratically below about 1e-11 s, and a step of h kicks the generalized-alpha
#: velocities by about 7e-12 / h m/s (6.8e-3 m/s at 1e-9 s, 8e-7 at 1e-7 s, 8e-9 at 1e-6 s, below
#: the 1 ms solver's own 2e-7 m/s error). The state held back moves by at most 1e-6 s times the
#: speed (5e-7 m at 0.5 m/s) and is caught up by the next step.
MIN_STEP_FRACTION = 1e-3


@dataclass
class _Running:
    """The running Exudyn instance of a :class:`Plant` between two resets, and the state read after each step."""

    model: object
    solver: object
    settings: object
    iteration: object = None  # solver.it, the wrapper fetched once (pybind makes a new one per access)
    system_data: object = None  # mbs.systemData, likewise
    platform_index: int = 6
    platform_reference: list = field(default_factory=lambda: [0.0] * 6)
    t: float = 0.0
    solved_t: float = 0.0  # the solver's time: behind t by the steps too short to solve (see Plant.advance)
    tau_values: tuple = (0.0, 0.0, 0.0)
    failed: str | None = None
    initialized: bool = False
    coordinates: list = field(default_factory=list)  # ODE2 coordinates at t (displacements)
    velocities: list = field(default_factory=list)
    pose: tuple | None = None  # computed on first request after a step
    forces: object = None  # numpy buffer of the actuator force vector, written every step


class Plant:
    """The Exudyn virtual prototype of the 3-PRS, steppable for co-simulation.

    Parameters
    ----------
    prototype : Prototype
        Robot data (see :func:`workbench.robot.load_prototype`).
    options : PlantOptions, optional

    Examples
    --------
    >>> plant = Plant(load_prototype(1))            # doctest: +SKIP
    >>> out = plant.reset(pose=(0.9, 0.0, 0.05))    # z, roll, pitch  # doctest: +SKIP
    >>> out = plant.step([130.0, 130.0, 130.0], 1e-3)  # doctest: +SKIP
    """

    def __init__(self, prototype: Prototype, options: PlantOptions | None = None):
        self.prototype = prototype
        self.options = options if options is not None else PlantOptions()
        self._run: _Running | None = None
        # The platform node sits at the centre of mass (see model.py): the centroid of
        # the joints seen from it, in the platform frame.
        centroid = geo.platform_centroid(prototype.geometry.lm) - np.asarray(prototype.platform.com, dtype=float)
        self._centroid_local = tuple(float(x) for x in centroid)
        lo, hi = prototype.geometry.stroke
        self._stroke_limits = (float(lo) - self.options.stroke_margin, float(hi) + self.options.stroke_margin)

    # -- life cycle ----------------------------------------------------------

    def reset(self, q0=None, pose=None, deflection=None) -> PlantOutputs:
        """Build the model at rest at an initial pose and initialise the solver.

        Parameters
        ----------
        q0 : array_like, shape (3,), optional
            Initial slider positions (m).
        pose : array_like, optional
            Initial ``(z, roll, pitch)`` of the platform (m, rad) instead of
            ``q0``. With neither, the level home pose.
        deflection : array_like, shape (3,), optional
            With an elastic transmission: an initial stretch of each spring (m,
            motor side minus slider) beyond the static one, for free responses.

        Returns
        -------
        PlantOutputs
            The outputs at ``t = 0`` (``tau`` zero).

        Raises
        ------
        WorkspaceError
            When the pose is out of reach or a slider is past its stroke.
        """
        exu = load_exudyn()

        from workbench.plant.multibody import build_model
        from workbench.plant.solver import implicit_solver

        self.close()
        g = self.prototype.geometry
        if q0 is not None and pose is not None:
            raise PlantInputError("plant reset: give either q0 or pose, not both")
        if pose is not None:
            pose = np.asarray(pose, dtype=float).reshape(-1)
            if pose.shape != (3,) or not np.all(np.isfinite(pose)):
                raise PlantInputError(f"plant reset: pose must be three finite numbers (z, roll, pitch), got {pose.tolist()}")
            config = kin.inverse_kinematics(g, pose[0], pose[1], pose[2])
        else:
            q = np.full(3, g.home) if q0 is None else np.asarray(q0, dtype=float).reshape(-1)
            if q.shape != (3,) or not np.all(np.isfinite(q)):
                raise PlantInputError(f"plant reset: q0 must be three finite numbers, got {np.asarray(q0).tolist()}")
            config = kin.forward_kinematics(g, q)
        preload = None
        if self.options.transmission is not None:
            # at rest in equilibrium under gravity: each spring carries G_i(q0), what the
            # motor side must push to hold the pose (J has no weight)
            from workbench.robot.dynamics import gravity_vector, parameter_vector

            preload = gravity_vector(g, parameter_vector(self.prototype, friction=False), config.q, config)[0]
            if deflection is not None:
                d = np.asarray(deflection, dtype=float).reshape(-1)
                if d.shape != (3,) or not np.all(np.isfinite(d)):
                    raise PlantInputError(f"plant reset: deflection must be three finite numbers (m), got {d.tolist()}")
                preload = preload + self.options.transmission.stiffness * d
        elif deflection is not None:
            raise PlantInputError("plant reset: deflection needs an elastic transmission (PlantOptions.transmission)")
        model = build_model(self.prototype, config, force_python_friction=self.options.python_friction,
                            transmission=self.options.transmission, ripple=self.options.ripple, preload=preload)
        integration = implicit_solver(self.options, model.mbs)
        solver = integration.solver
        sd = model.mbs.systemData
        i0 = model.platform_offset
        ref = np.asarray(sd.GetODE2Coordinates(exu.ConfigurationType.Reference))[i0:i0 + 6]
        run = _Running(model, solver, integration.settings, iteration=solver.it, system_data=sd, platform_index=i0,
                       platform_reference=ref.tolist())
        run.coordinates = sd.GetODE2Coordinates().tolist()
        run.velocities = sd.GetODE2Coordinates_t().tolist()
        run.forces = np.array(model.mbs.GetObjectParameter(model.actuator_forces, "forceVector"), dtype=float)
        self._run = run
        return self.outputs()

    def close(self) -> None:
        """Finalise the solver and drop the running instance (idempotent)."""
        run, self._run = self._run, None
        if run is not None and run.initialized:
            try:
                run.solver.FinalizeSolver(run.model.mbs, run.settings)
            except Exception:  # noqa: BLE001 - the instance is dropped anyway
                pass

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    # -- stepping ------------------------------------------------------------

    @property
    def time(self) -> float:
        """Current simulation time (s)."""
        return self._require().t

    def step(self, tau, h: float) -> PlantOutputs:
        """Advance from ``t`` to ``t + h`` with constant actuator forces.

        Parameters
        ----------
        tau : array_like, shape (3,)
            Actuator forces (N) along ``+z`` on the sliders.
        h : float
            Communication step (s): any step >= 0. A step of zero, or one that would leave the
        solver less than :data:`MIN_STEP_FRACTION` of the internal step to solve, advances the
        time only; the state is integrated over it with the next longer step (FMI lets a host
        take any step; an accumulated last step of 1e-13 s is the usual case).

        Returns
        -------
        PlantOutputs

        Raises
        ------
        PlantInputError
            Non-finite forces or a negative or non-finite step.
        PlantSolverError
            The solver did not converge or the state became non-finite; the
            plant must be reset before it steps again.
        WorkspaceError
            A slider left its stroke (with ``options.check_stroke``).
        """
        try:
            t1, t2, t3 = tau
        except (TypeError, ValueError):
            raise PlantInputError(
                f"plant step: expected 3 actuator forces, got shape {np.shape(tau)}"
            ) from None
        self.advance(t1, t2, t3, h)
        return self.outputs()

    def advance(self, tau1: float, tau2: float, tau3: float, h: float) -> None:
        """Advance from ``t`` to ``t + h`` like :meth:`step`, without building the outputs.

        The lean form for a caller that reads only some outputs afterwards
        (the plant FMU: :meth:`slider_states`, :meth:`pose`); the checks and
        errors are those of :meth:`step`.
        """
        run = self._run
        if run is None or run.failed:
            run = self._require()
        try:
            t1, t2, t3 = float(tau1), float(tau2), float(tau3)
        except (TypeError, ValueError):
            raise PlantInputError(
                f"plant step: expected 3 actuator forces (numbers), got {[tau1, tau2, tau3]!r}"
            ) from None
        if not (math.isfinite(t1) and math.isfinite(t2) and math.isfinite(t3)):
            raise PlantInputError(f"plant step at t = {run.t:.6g} s: actuator forces must be finite, got {[t1, t2, t3]}")
        if not (math.isfinite(h) and h >= 0):
            raise PlantInputError(f"plant step at t = {run.t:.6g} s: step must be zero or positive and finite, "
                                  f"got {h!r}")
        model = run.model
        mbs = model.mbs
        (w1, w2, w3) = model.load_offsets
        i1, i2, i3 = model.force_slots  # 2, 8, 14 (rigid) or 0, 1, 2 (motor side)
        f = run.forces  # the force vector of model.actuator_forces (zero but at the slots)
        f[i1], f[i2], f[i3] = w1 + t1, w2 + t2, w3 + t3
        mbs.SetObjectParameter(model.actuator_forces, "forceVector", f)
        run.tau_values = (t1, t2, t3)
        t_new = run.t + h
        if t_new - run.solved_t < MIN_STEP_FRACTION * self.options.internal_step:
            # A step of zero, or shorter than the solver can take (Exudyn's Newton iteration fails
            # erratically below about 1e-11 s): the clock advances, the state stays the solver's, at
            # most that much earlier; the next longer step integrates over both.
            run.t = t_new
            return
        try:
            if not run.initialized:
                # Initialise with the first forces applied, so that the initial
                # accelerations (generalized-alpha's start values) match them.
                run.initialized = True
                if run.solver.InitializeSolver(mbs, run.settings) is False:
                    raise PlantSolverError("the solver could not be initialised at the initial pose")
            run.iteration.endTime = t_new
            ok = run.solver.SolveSteps(mbs, run.settings)
        except Exception as exc:  # Exudyn raises on internal failures
            ok = False
            detail = f": {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
        else:
            detail = ""
        if not ok:
            run.failed = f"the Exudyn solver did not converge between t = {run.t:.6g} s and {t_new:.6g} s{detail}"
            raise PlantSolverError(
                f"plant step: {run.failed} (forces {[t1, t2, t3]} N); reset the plant"
            )
        run.t = run.solved_t = t_new
        sd = run.system_data
        # Python floats, not numpy scalars: this runs every communication step,
        # and scalar arithmetic on numpy float64 costs several times more.
        c = run.coordinates = sd.GetODE2Coordinates().tolist()
        v = run.velocities = sd.GetODE2Coordinates_t().tolist()
        run.pose = None
        if not math.isfinite(sum(c) + sum(v)):  # any NaN or inf makes the sum non-finite
            run.failed = f"the state became non-finite at t = {t_new:.6g} s"
            raise PlantSolverError(f"plant step: {run.failed}; reset the plant")
        if self.options.check_stroke:
            low, high = self._stroke_limits
            o1, o2, o3 = model.rod_offsets
            q1, q2, q3 = c[o1 + 2], c[o2 + 2], c[o3 + 2]
            if not (low <= q1 <= high and low <= q2 <= high and low <= q3 <= high):
                lo, hi = self.prototype.geometry.stroke
                leg, qi = next((k, v) for k, v in enumerate((q1, q2, q3)) if not low <= v <= high)
                run.failed = f"slider {leg + 1} left its stroke"
                raise WorkspaceError(
                    f"plant step at t = {t_new:.6g} s: slider position q{leg + 1} = {qi:.6g} m is outside the "
                    f"stroke [{lo:g}, {hi:g}] m (forces {[t1, t2, t3]} N); reset the plant"
                )

    # -- reading -------------------------------------------------------------

    def outputs(self) -> PlantOutputs:
        """The current outputs without stepping (``ddq`` is zero before the first step)."""
        run = self._require(allow_failed=True)
        c, v = run.coordinates, run.velocities
        a_ = run.system_data.GetODE2Coordinates_tt().tolist() if run.initialized else [0.0] * len(v)
        m = run.model
        o1, o2, o3 = m.rod_offsets
        k1, k2, k3 = m.angle_index
        s1, s2, s3 = m.angle_sign
        # One array for all outputs, handed out as views (one allocation, not six).
        y = np.array((c[o1 + 2], c[o2 + 2], c[o3 + 2], v[o1 + 2], v[o2 + 2], v[o3 + 2],
                      a_[o1 + 2], a_[o2 + 2], a_[o3 + 2], s1 * c[o1 + k1], s2 * c[o2 + k2], s3 * c[o3 + k3],
                      s1 * v[o1 + k1], s2 * v[o2 + k2], s3 * v[o3 + k3], *self.pose(), *run.tau_values))
        return PlantOutputs._make(run.t, y[0:3], y[3:6], y[6:9], y[9:12], y[12:15], y[15:21], y[21:24])

    def slider_states(self) -> tuple[float, float, float, float, float, float]:
        """``q1, q2, q3, dq1, dq2, dq3`` at the current time as Python floats (the cheapest read)."""
        run = self._run
        c, v = run.coordinates, run.velocities
        o1, o2, o3 = run.model.rod_offsets
        return c[o1 + 2], c[o2 + 2], c[o3 + 2], v[o1 + 2], v[o2 + 2], v[o3 + 2]

    def motor_states(self) -> tuple[float, float, float, float, float, float]:
        """Motor-side ``x_m1..3, v_m1..3`` (slider-equivalent travel, m and m/s) as Python floats.

        With an elastic transmission, the motor-side coordinates; with the
        rigid one, the slider states (the motor and the slider move as one).
        """
        run = self._run
        o = run.model.motor_offset
        if o is None:
            return self.slider_states()
        c, v = run.coordinates, run.velocities
        return c[o], c[o + 1], c[o + 2], v[o], v[o + 1], v[o + 2]

    @property
    def applied_forces(self) -> tuple[float, float, float]:
        """The actuator forces applied over the last step (N), as Python floats."""
        return self._require(allow_failed=True).tau_values

    def pose(self) -> tuple[float, float, float, float, float, float]:
        """Platform pose ``x, y, z, roll, pitch, yaw`` (m, rad) at the current time.

        Computed from the platform node's coordinates on the first request
        after a step and kept until the next one.
        """
        run = self._require(allow_failed=True)
        if run.pose is not None:
            return run.pose
        c, i, ref = run.coordinates, run.platform_index, run.platform_reference
        # Platform: node coordinates are displacements from the reference;
        # Tait-Bryan angles R = Rx(a) Ry(b) Rz(c).
        x0, y0, z0 = ref[0] + c[i], ref[1] + c[i + 1], ref[2] + c[i + 2]
        a, b, g = ref[3] + c[i + 3], ref[4] + c[i + 4], ref[5] + c[i + 5]
        ca, sa, cb, sb, cg, sg = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(g), math.sin(g)
        r00, r01, r02 = cb * cg, -cb * sg, sb
        r10, r11 = ca * sg + sa * sb * cg, ca * cg - sa * sb * sg
        r20, r21, r22 = sa * sg - ca * sb * cg, sa * cg + ca * sb * sg, ca * cb
        cx, cy, cz = self._centroid_local
        run.pose = (
            x0 + r00 * cx + r01 * cy + r02 * cz,
            y0 + r10 * cx + r11 * cy - sa * cb * cz,
            z0 + r20 * cx + r21 * cy + r22 * cz,
            math.atan2(r21, r22),
            math.asin(min(1.0, max(-1.0, -r20))),
            math.atan2(r10, r00),
        )
        return run.pose

    def body_states(self) -> BodyStates:
        """Position, orientation and velocity of the 7 bodies, read from Exudyn."""
        import exudyn as exu

        run = self._require(allow_failed=True)
        mbs = run.model.mbs
        ovt = exu.OutputVariableType
        origins = np.empty((7, 3))
        rotations = np.empty((7, 3, 3))
        vel = np.empty((7, 3))
        omega = np.empty((7, 3))
        model = run.model
        for leg in range(3):
            n = model.rod_nodes[leg]
            s, r = geo.SLIDER_BODIES[leg], geo.ROD_BODIES[leg]
            origins[s] = origins[r] = mbs.GetNodeOutput(n, ovt.Position)
            vel[s] = vel[r] = mbs.GetNodeOutput(n, ovt.Velocity)
            rotations[s], omega[s] = np.eye(3), 0.0
            rotations[r] = np.asarray(mbs.GetNodeOutput(n, ovt.RotationMatrix)).reshape(3, 3) @ model.rod_frame_offsets[leg]
            omega[r] = mbs.GetNodeOutput(n, ovt.AngularVelocity)
        n, pb = run.model.platform_node, geo.PLATFORM_BODY
        # The node is at the centre of mass; report the platform frame's origin.
        rotations[pb] = np.asarray(mbs.GetNodeOutput(n, ovt.RotationMatrix)).reshape(3, 3)
        omega[pb] = mbs.GetNodeOutput(n, ovt.AngularVelocity)
        com = rotations[pb] @ model.platform_com
        origins[pb] = np.asarray(mbs.GetNodeOutput(n, ovt.Position)) - com
        vel[pb] = np.asarray(mbs.GetNodeOutput(n, ovt.Velocity)) - np.cross(omega[pb], com)
        return BodyStates(origins, rotations, vel, omega)

    def degrees_of_freedom(self) -> dict:
        """Exudyn's count of degrees of freedom and redundant constraints."""
        run = self._require(allow_failed=True)
        return dict(run.model.mbs.ComputeSystemDegreeOfFreedom(verbose=False))

    def mass_matrix(self) -> np.ndarray:
        """Exudyn's mass matrix of all the model's ODE2 coordinates at the current state.

        Returns
        -------
        ndarray, shape (n, n)
            ``n`` = 24 with the rigid transmission, 27 with the elastic one
            (order of the system's ODE2 vector, see :class:`~workbench.plant.multibody.ExudynModel`).

        Raises
        ------
        PlantError
            Before the first step: the solver is initialised with the first forces.
        """
        run = self._require(allow_failed=True)
        if not run.initialized:
            raise PlantError("plant: the mass matrix is available after the first step (the solver starts there)")
        run.solver.ComputeMassMatrix(run.model.mbs)
        return np.asarray(run.solver.GetSystemMassMatrix())

    @property
    def friction_mechanism(self) -> str:
        """How friction is evaluated: ``"none"``, ``"builtin"`` (C++ law) or ``"python"``."""
        return self._require(allow_failed=True).model.friction_mechanism

    @property
    def exudyn_model(self):
        """The :class:`~workbench.plant.multibody.ExudynModel` of the running instance."""
        return self._require(allow_failed=True).model

    def _require(self, allow_failed: bool = False) -> _Running:
        if self._run is None:
            raise PlantError("plant: call reset() before stepping or reading it")
        if self._run.failed and not allow_failed:
            raise PlantError(f"plant: {self._run.failed}; call reset() before stepping again")
        return self._run

