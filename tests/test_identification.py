"""Identification without the plant: base parameters, WLS, reduction loop, feasibility checks, excitation."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.errors import IdentificationError
from workbench.identification import base as bp
from workbench.identification import excitation as ex
from workbench.experiments.data import trajectory_dir
from workbench.experiments.pipeline import IDENT_TRAJECTORIES, VALIDATION_TRAJECTORY
from workbench.identification.reduction import (
    FeasibilityCheck,
    ReductionOptions,
    consistent_point,
    pseudo_inertia,
    reduce_parameters,
    sdp_check,
    sign_check,
    sign_kind,
)
from workbench.identification.simplification import SimplificationOptions, simplification
from workbench.identification.wls import weighted_least_squares
from workbench.robot import dynamics as dyn
from workbench.robot.trajectory import load_trajectory


@pytest.fixture(scope="module")
def base1(proto1):
    return bp.base_parameters(proto1.geometry, bp.BaseOptions(n_samples=150))


def test_base_rank_and_forces(proto1, base1):
    # 28 base parameters: 9 platform + 3x3 rod/leg + 3 J + 6 friction (Fig. 8 of the paper also ends at 28)
    assert base1.rank == 28
    q, dq, ddq = bp.random_samples(proto1.geometry, bp.BaseOptions(n_samples=40, seed=7))
    w = dyn.regressor(proto1.geometry, q, dq, ddq)
    full = w @ dyn.parameter_vector(proto1)
    reduced = base1.regressor(w) @ base1.true_values(proto1)
    # the base model is an exact reparametrisation: only rounding of the 12-digit coefficients remains
    assert_allclose(reduced, full, rtol=0, atol=1e-8 * np.abs(full).max())
    assert base1.combinations[base1.columns.index("J1")] == {"J1": 1.0}


def test_base_synthetic_dependency():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 2))
    w = np.column_stack([a[:, 0], a[:, 1], a[:, 0] + 2 * a[:, 1], np.zeros(50)])
    b = bp.find_base_parameters(w, names=("p", "q", "r", "z"), order=[2, 0, 1, 3])
    assert b.rank == 2
    assert b.columns == ("r", "p")
    # beta_r = r + q/2 ... : q's column is (r - p)/2, so q splits over both kept columns
    assert_allclose(b.mapping @ np.array([1.0, 1.0, 1.0, 5.0]), [1.5, 0.5], atol=1e-12)


def _synthetic(seed, n=400):
    """y = X theta + noise; theta5 is negative (infeasible for a 'positive' parameter) and poorly excited."""
    rng = np.random.default_rng(seed)
    scales = np.array([1.0, 1.0, 0.5, 0.05, 0.002])
    theta = np.array([10.0, 5.0, 2.0, 1.0, -1.0])
    x = rng.normal(size=(n, 1, 5)) * scales
    y = x @ theta + rng.normal(0, 0.05, (n, 1))
    return x, y, theta


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reduction_loop_known_answer(seed):
    x, y, theta = _synthetic(seed)
    names = ("a", "b", "c", "d", "e")

    def check(kept, res):
        bad = [names[i] for i, v in zip(kept, res.values) if v <= 0]
        return [FeasibilityCheck("sign", not bad, tuple(bad))]

    red = reduce_parameters(x, y, names, check, ReductionOptions(full_path=True))
    # e has by far the largest relative std (|theta|/std ~ 1*0.002*sqrt(400)/0.05 < 1): removed first,
    # after which every estimate is positive: the reduced set is {a, b, c, d}
    assert red.steps[0].removed == 4
    assert red.reduced.kept == (0, 1, 2, 3)
    assert red.reduced_index == 1
    assert [len(s.kept) for s in red.steps] == [5, 4, 3, 2, 1]
    # d's column scale 0.05 gives std ~ 0.05/(0.05*20) = 0.05: within 5 std of the truth
    assert np.all(np.abs(red.reduced.result.values - theta[:4]) <= 5 * red.reduced.result.std)


def test_reduction_no_feasible_set():
    x, y, _ = _synthetic(0)
    with pytest.raises(IdentificationError, match="no feasible"):
        reduce_parameters(x, y, "abcde", lambda k, r: [FeasibilityCheck("never", False, ("x",))])


def test_reduction_reaching_its_floor_is_reported_not_a_fallback():
    """A loop whose every set is infeasible ends at its floor: no reduced step, and the result says so."""
    x, y, _ = _synthetic(0)
    red = reduce_parameters(x, y, "abcde", lambda k, r: [FeasibilityCheck("never", False, ("x",))],
                            ReductionOptions(min_parameters=2, allow_infeasible=True))
    assert not red.feasible_found and red.reduced is None and red.reduced_index is None
    assert [len(s.kept) for s in red.steps] == [5, 4, 3, 2]  # every set down to the floor was checked
    assert all(s.checks for s in red.steps)
    assert "floor of 2" in red.describe() and "no Model 2" in red.describe()


def _prm_data(proto, sigma: float, n: int, seed: int):
    """Synthetic 3-PRS data with known truth: the base regressor at random poses, forces of the true parameters plus noise."""
    base = bp.base_parameters(proto.geometry)
    q, dq, ddq = bp.random_samples(proto.geometry, bp.BaseOptions(n_samples=n, seed=seed))
    w = base.regressor(dyn.regressor(proto.geometry, q, dq, ddq, smoothing_velocity=1e-3))
    beta = base.true_values(proto)
    tau = w @ beta + sigma * np.random.default_rng(seed).normal(size=(n, 3))
    return base, w, tau, beta


def _paper_check(base):
    def check(kept, res):
        sign = sign_check(res.values, [base.combinations[i] for i in kept], [base.keys[i] for i in kept])
        if not sign.feasible:
            return [sign, FeasibilityCheck("sdp", False, ("not run",), "skipped")]
        return [sign, sdp_check(base.mapping, kept, res.values, ties=base.ties)]
    return check


def test_loop_keeps_the_complete_set_on_exact_data(proto1):
    """Exact forces of the true parameters: the complete estimate is the (consistent) truth, nothing is removed."""
    base, w, tau, beta = _prm_data(proto1, 0.0, 300, 5)
    red = reduce_parameters(w, tau, base.keys, _paper_check(base), ReductionOptions(full_path=False, allow_infeasible=True))
    assert red.reduced_index == 0 and len(red.reduced.kept) == base.rank == 28
    # the estimate is the truth to the regression's rounding (relative 1e-9 of the largest value)
    assert_allclose(red.complete.result.values, beta, rtol=0, atol=1e-9 * np.abs(beta).max())


def test_loop_removes_parameters_when_the_complete_estimate_is_infeasible(proto1):
    """Known truth, noisy forces: the complete estimate breaks a physical bound, the loop removes until feasible.

    100 poses and 300 N of white noise leave the rods' and platform's small parameters poorly
    determined (relative std above 100 %), so the complete estimate is not physical; the kept
    estimate of the first feasible set is, removed parameters free, and it has fewer parameters.
    """
    base, w, tau, beta = _prm_data(proto1, 300.0, 100, 7)
    red = reduce_parameters(w, tau, base.keys, _paper_check(base), ReductionOptions(full_path=False, allow_infeasible=True))
    assert not red.complete.feasible
    assert red.feasible_found and 0 < red.reduced_index and len(red.reduced.kept) < base.rank
    assert red.reduced.feasible and all(c.feasible for c in red.reduced.checks)
    # the removed parameters are the worst determined: each removal took the largest relative std then
    for step in red.steps[:-1]:
        assert step.removed == step.kept[int(np.argmax(step.result.rel_std))]
    # judged as identified: the consistent set's image is the kept estimate itself (verification tolerance 1e-6)
    point = next(c.point for c in red.reduced.checks if c.name == "sdp")
    image = base.mapping @ point.phi
    kept = list(red.reduced.kept)
    assert_allclose(image[kept], red.reduced.result.values, rtol=1e-6, atol=1e-6)


def test_wls_weights_and_std():
    rng = np.random.default_rng(3)
    n, p = 2000, 3
    x = rng.normal(size=(n, 2, p))
    theta = np.array([1.0, -2.0, 0.5])
    sig = np.array([0.1, 1.0])
    y = x @ theta + rng.normal(size=(n, 2)) * sig
    res = weighted_least_squares(x, y)
    # residual std per joint from 2000 samples: within 5 % (chi-square spread ~ 1.6 %)
    assert_allclose(res.joint_sigma, sig, rtol=0.05)
    # std of the weighted estimate ~ 1/sqrt(sum 1/sigma^2 * n) = 0.0022; estimate within 4 std
    assert_allclose(res.values, theta, atol=4 * res.std.max())
    assert_allclose(res.std, 1 / np.sqrt(n * (1 / sig**2).sum()), rtol=0.1)
    assert_allclose(res.rel_std, 100 * res.std / np.abs(res.values), rtol=1e-12)


@pytest.mark.parametrize("case", ["too_few", "rank", "zero", "shape"])
def test_wls_bad_input(case):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3, 4))
    y = rng.normal(size=(50, 3))
    if case == "too_few":
        x, y, match = x[:2], y[:2], "samples"
    elif case == "rank":
        x[:, :, 3] = x[:, :, 0] * 2.0
        match = "rank-deficient"
    elif case == "zero":
        x[:, :, 2] = 0.0
        match = "zero column"
    else:
        y, match = y[:, :2], "does not match"
    with pytest.raises(IdentificationError, match=match):
        weighted_least_squares(x, y, names=["a", "b", "c", "d"])


def test_sign_rules():
    assert sign_kind({"m3": 1.0, "Izz2": 2.2}) == "positive"
    assert sign_kind({"J1": 1.0}) == "nonnegative"
    assert sign_kind({"m2": 1.0, "Izz2": -2.2}) == "free"
    assert sign_kind({"mx3": 1.0}) == "free"
    chk = sign_check(np.array([-1.0, 2.0]), [{"m3": 1.0}, {"Fc1": 1.0}], ["b01", "b23"])
    assert not chk.feasible and "b01" in chk.violations[0]


def test_sdp_true_values_feasible(proto1, base1):
    beta = base1.true_values(proto1)
    all_idx = list(range(base1.rank))
    assert sdp_check(base1.mapping, all_idx, beta).feasible
    bad = beta.copy()
    bad[base1.columns.index("m3")] = -5.0  # platform mass + rods' Izz/lr^2 cannot be negative
    assert not sdp_check(base1.mapping, all_idx, bad).feasible


def test_no_slack_an_estimate_just_past_a_bound_is_infeasible(proto1, base1):
    """The kept estimate is judged as identified: a value a hair past a physical bound fails, whatever its std.

    The earlier reading let the values move by 3 standard deviations (with an inflated covariance,
    about 14 textbook ones) and so accepted every set; there is no std argument any more.
    """
    beta = base1.true_values(proto1)
    j = base1.columns.index("J1")
    bad = beta.copy()
    bad[j] = -1e-3  # J1 >= 0 (an actuator inertia); a millikilogram past it
    assert not sdp_check(base1.mapping, list(range(base1.rank)), bad).feasible


@pytest.mark.parametrize("column", ["m3", "mx3", "Izz3", "m2"])
def test_removed_parameters_are_free_in_the_check(proto1, base1, column):
    """Known truth: remove a base parameter whose true value is not zero; the kept true values stay feasible.

    The removed parameter is free in the check, so the true set is the consistent standard set
    that maps to the kept values. Held at zero (the earlier reading, which the controller's use
    suggested) the check refused these sets, and the loop worked against itself.
    """
    beta = base1.true_values(proto1)
    j = base1.columns.index(column)
    assert abs(beta[j]) > 1e-3
    kept = [k for k in range(base1.rank) if k != j]
    chk = sdp_check(base1.mapping, kept, beta[kept])
    assert chk.feasible, chk.violations
    assert chk.point.removed_residual > 1e-3 * abs(beta[j])  # the set found does use the freedom


def test_feasible_point_is_physical_and_its_image(proto1, base1):
    """The point the check returns is consistent and maps to the kept values (verification tolerance, 1e-6 relative)."""
    beta = base1.true_values(proto1)
    j = base1.columns.index("my2")
    kept = [k for k in range(base1.rank) if k != j]
    chk = sdp_check(base1.mapping, kept, beta[kept])
    assert chk.feasible
    phi = chk.point.phi
    for b in range(7):
        # PSD up to the solver's tolerance (1e-6 relative, SDPOptions.tolerance), masses above 0.1 kg
        assert np.linalg.eigvalsh(pseudo_inertia(phi[10 * b:10 * b + 10]))[0] > -1e-6 * max(1, np.abs(phi).max())
        assert phi[10 * b] >= 0.1 * (1 - 1e-6)
    image = base1.mapping @ phi
    assert_allclose(image[kept], beta[kept], rtol=1e-6, atol=1e-6)
    assert_allclose(chk.point.values, image[kept], rtol=0, atol=1e-12)


def test_consistent_point_of_an_infeasible_estimate(proto1, base1):
    """Model 3: an estimate with a negative platform mass term moves to a consistent point, nearest under its covariance."""
    beta = base1.true_values(proto1)
    est = beta.copy()
    k = base1.columns.index("m3")
    est[k] = -2.0
    std = 0.01 * np.maximum(np.abs(beta), 1e-2)
    std[k] = 5.0  # the poorly determined one moves, the others (tight) barely
    chk = consistent_point(base1.mapping, est, np.diag(std ** 2))
    assert chk.feasible
    assert sdp_check(base1.mapping, list(range(base1.rank)), chk.point.values).feasible
    others = np.abs(chk.point.shift_std[np.arange(base1.rank) != k])
    assert abs(chk.point.shift_std[k]) > 0.1 and np.median(others) < abs(chk.point.shift_std[k])
    # a consistent estimate is its own nearest point
    own = consistent_point(base1.mapping, beta, np.diag(std ** 2))
    assert_allclose(own.point.values, beta, rtol=0, atol=0)


@pytest.mark.parametrize("legs, rods, rank", [(False, False, 28), (True, False, 22), (False, True, 25), (True, True, 21)])
def test_simplification_ties_and_exact_forces(proto1, legs, rods, rank):
    """Each simplification is an exact reparametrisation for a robot that obeys it (the prototypes do)."""
    opts = SimplificationOptions(symmetric_legs=legs, straight_rods=rods)
    simp = simplification(opts)
    phi = dyn.parameter_vector(proto1)
    # the prototypes obey the ties: identical legs, rods' centre of mass on their axis
    assert_allclose(simp.ties @ phi, 0.0, atol=1e-12)
    assert_allclose(simp.expand @ (simp.sum_matrix @ phi), phi, rtol=0, atol=1e-12)
    base = bp.base_parameters(proto1.geometry, bp.BaseOptions(n_samples=150), opts)
    assert base.rank == rank
    q, dq, ddq = bp.random_samples(proto1.geometry, bp.BaseOptions(n_samples=40, seed=7))
    w = dyn.regressor(proto1.geometry, q, dq, ddq)
    full = w @ phi
    # 12-digit coefficients: only their rounding remains (as for the unsimplified base)
    assert_allclose(base.regressor(w) @ base.true_values(proto1), full, rtol=0, atol=1e-8 * np.abs(full).max())
    # a robot whose legs differ breaks the symmetric model: the forces then differ (the tie is real)
    if legs:
        other = phi.copy()
        other[dyn.PARAMETER_NAMES.index("m2")] += 1.0
        assert np.abs(base.regressor(w) @ (base.mapping @ other) - w @ other).max() > 1.0


def test_excitation_starts_at_rest(proto1):
    opts = ex.ExcitationOptions()
    x = np.random.default_rng(0).uniform(-0.05, 0.05, 24)
    traj = ex.trajectory_from_free(x, proto1.geometry, opts)
    q, dq, ddq = traj.evaluate(0.0)
    assert_allclose(q, proto1.geometry.home, atol=1e-12)
    assert_allclose(dq, 0.0, atol=1e-12)
    assert_allclose(ddq, 0.0, atol=1e-12)


@pytest.mark.parametrize("name", [*IDENT_TRAJECTORIES, VALIDATION_TRAJECTORY])
def test_committed_trajectories_valid(proto1, name):
    traj = load_trajectory(trajectory_dir() / f"{name}.toml")
    res = ex.check_trajectory(traj, proto1.geometry)
    assert res.peak_speed <= 0.4 and 0.0 <= res.q_range[0] and res.q_range[1] <= 0.5
    assert_allclose(traj.evaluate(0.0)[1], 0.0, atol=1e-12)


def test_trajectory_outside_workspace(proto1):
    from dataclasses import replace

    traj = load_trajectory(trajectory_dir() / "ident_1.toml")
    moved = replace(traj, q0=traj.q0 + 0.3)
    with pytest.raises(IdentificationError, match="outside the stroke"):
        ex.check_trajectory(moved, proto1.geometry, name="moved")


@pytest.mark.parametrize("prototype", ["prototype1", "prototype2", "prototype3", "rig"])
def test_committed_models_have_a_positive_definite_mass_matrix(prototype):
    """Model 3 as committed: M - diag(J) (J and friction at zero) positive definite at 1000 random poses.

    Model 2 (where the loop found one), as the controller uses it (its removed parameters at zero):
    the whole M, which the controller inverts, positive definite at the same poses. Its rigid-body
    part M - diag(J) is not, on Prototypes 2 and 3: the paper's feasibility leaves the removed
    parameters free, and a consistent standard set for the kept values needs them (the platform's
    and rods' terms it removes); set to zero, the rigid-body part loses what they carried
    (-73 and -115 kg at these poses; the study's report gives it per seed). That is a finding of
    the paper's reading, reported, not a property this test may claim.
    Model 1's least eigenvalue is reported (identification report, study report), not asserted:
    nothing makes a least-squares estimate physical.
    """
    from workbench.identification.checks import least_rigid_body_eigenvalue
    from workbench.identification.base import random_samples, BaseOptions
    from workbench.robot import load_prototype
    from workbench.robot.dynamic_model import load_model
    from workbench.robot.prototype import models_dir

    folder = models_dir() / "identified" / prototype
    geometry = load_prototype("rig" if prototype == "rig" else prototype).geometry
    consistent = load_model(folder / "consistent.toml")
    assert consistent.kind == "consistent" and consistent.covariance is not None
    # poses drawn with another seed than the identification's own check
    assert least_rigid_body_eigenvalue(consistent, geometry, 1000, seed=3) > 0.0
    complete = load_model(folder / "complete.toml")
    if (folder / "reduced.toml").is_file():
        reduced = load_model(folder / "reduced.toml")
        assert reduced.kind == "reduced" and reduced.provenance.get("feasible_set_found") is True
        q, _, _ = random_samples(geometry, BaseOptions(n_samples=1000, seed=3))
        assert np.min(np.linalg.eigvalsh(reduced.mass_matrix(geometry, q))) > 0.0
    else:  # no Model 2: the committed Model 1 says why
        assert "no feasible set" in complete.provenance["reduction"]


def test_the_checks_programmes_are_compiled_once(base1):
    """Both semidefinite programmes are DPP, so cvxpy compiles each once (prepare_checks) and a check only
    substitutes its parameters; a programme that is not DPP is compiled again at every check (about 70 ms
    each: Prototype 3's loop runs ten)."""
    from workbench.identification.reduction import SDPOptions, _compiled, prepare_checks

    prepare_checks(base1.mapping, SDPOptions())
    sdp = _compiled(np.asarray(base1.mapping, dtype=float), None, SDPOptions())
    assert sdp.feasibility.is_dpp() and sdp.projection.is_dpp()
    assert sdp.feasibility._cache.param_prog is not None and sdp.projection._cache.param_prog is not None
