"""The joint stage (geometry and poses together): its Gauss-Newton gradient is the gradient of
the cost it minimises, prior rows included; poses on a bound do not stall it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from osimcal.calibration.default_job import free_axes
from osimcal.calibration.geometry import linear_geometry
from osimcal.calibration import lsq
from osimcal.calibration.joint import _held, _normal_equations, _schur, _state, solve_joint
from osimcal.calibration.parameters import build_parameters
from osimcal.calibration.stage1 import Stage1Problem, isotropy_prior
from osimcal.model import load_model
from tests.builders import random_poses

WHOLEBODY = Path(__file__).resolve().parents[2] / "models" / "osim" / "wholebody.osim"


def test_joint_gradient_matches_finite_differences():
    model = load_model(WHOLEBODY)
    params = build_parameters(model, list(range(len(model.markers))), uncertain=free_axes(WHOLEBODY), per_axis=True)
    q = random_poses(model, 3, seed=8)
    rng = np.random.default_rng(8)
    targets = model.marker_positions(q) + rng.normal(0, 0.01, (3, len(model.markers), 3))
    M, D = len(model.markers), len(params.displacements)
    problem = Stage1Problem(linear_geometry(model, q), targets, np.ones(M), np.full(len(model.bodies), 1.02), params.tie_matrix(),
                            params.displacements, (0.8, 1.2), 0.05, np.full(D, 0.01), rng.uniform(0.002, 0.01, (3, M)),
                            np.array([1.0, 0.5, 0.25]), isotropy_prior(params.n_factors, 0.02))
    ind = model.independent
    theta = np.r_[rng.uniform(0.95, 1.05, params.n_factors), rng.normal(0, 0.01, len(params.displacements))]
    u = q[:, ind] + rng.normal(0, 0.02, (3, ind.size))
    state = _state(problem, model, theta, u, ind, q[0])
    cols = np.arange(ind.size)
    _, g_t, _, _, g_q = _normal_equations(model, state, cols, params.displacements[:, 0].astype(int))

    def cost_at(theta_, u_):
        return _state(problem, model, theta_, u_, ind, q[0]).cost

    h = 1e-6
    for j in list(range(params.n_factors)) + [params.n_factors, theta.size - 1]:
        e = np.zeros_like(theta)
        e[j] = h
        fd = (cost_at(theta + e, u) - cost_at(theta - e, u)) / (2 * h)
        assert abs(fd - 2 * g_t[j]) <= 1e-5 * max(1.0, abs(fd)), (j, fd, 2 * g_t[j])
    for f, c in ((0, 0), (1, 7), (2, ind.size - 1)):
        e = np.zeros_like(u)
        e[f, c] = h
        fd = (cost_at(theta, u + e) - cost_at(theta, u - e)) / (2 * h)
        assert abs(fd - 2 * g_q[f, c]) <= 1e-5 * max(1.0, abs(fd)), (f, c, fd, 2 * g_q[f, c])



def test_poses_beyond_a_bound_do_not_stall_the_joint_stage():
    """A subject whose knees flex past the model's clamped range (a real walk can): those
    frames' knee angles end on the bound, and the geometry and every other pose still converge
    as Gauss-Newton does. Clipping the poses' free steps instead left lai2017's noiseless truth
    subject (seed 6) at its 60-iteration cap, 5.8 mm length RMS, still descending."""
    model = load_model(WHOLEBODY)
    params = build_parameters(model, list(range(len(model.markers))), uncertain=free_axes(WHOLEBODY))
    M, D, ind = len(model.markers), len(params.displacements), model.independent
    clamped = np.array([model.coordinates[i].clamped for i in ind])
    lower = np.array([model.coordinates[i].range[0] for i in ind])
    upper = np.array([model.coordinates[i].range[1] for i in ind])
    knees = np.flatnonzero(clamped & np.array(["knee" in model.coordinates[i].name for i in ind]))
    assert knees.size, "the whole-body model has clamped knee coordinates"
    q = random_poses(model, 12, seed=3)
    q[:6, ind[knees]] = lower[knees] - 0.15  # half the frames flex 0.15 rad past the range
    problem = Stage1Problem(linear_geometry(model, q), model.marker_positions(q), np.ones(M), np.ones(len(model.bodies)),
                            params.tie_matrix(), params.displacements, (0.8, 1.2), 0.05, np.full(D, 0.01), 0.002)
    lower, upper = np.where(clamped, lower, -np.inf), np.where(clamped, upper, np.inf)
    start = q.copy()
    start[:, ind] = np.clip(q[:, ind] + 0.02, lower, upper)
    theta0 = np.r_[np.full(params.n_factors, 1.03), np.zeros(D)]
    theta, q_fit, info = solve_joint(problem, theta0, model, start, free=np.ones(ind.size, dtype=bool), lower=lower,
                                     upper=upper, settings=lsq.POLISH)
    assert info["iterations"] < 30 and info["converged"], info
    assert np.allclose(q_fit[:6, ind[knees]], lower[knees], atol=1e-12)
    state = _state(problem, model, theta, q_fit[:, ind], ind, q_fit[0])
    system = _normal_equations(model, state, np.arange(ind.size), params.displacements[:, 0].astype(int))
    held = _held(q_fit[:, ind], system[4], lower, upper)
    assert held[:6, knees].all()  # the bound holds them: the cost falls beyond it
    S, b, inv_qt = _schur(system, 0.0, held)  # the undamped Gauss-Newton step from the end finds nothing lower
    step_t = np.linalg.solve(S, b)
    step_q = -(inv_qt[..., -1] + inv_qt[..., :-1] @ step_t)
    after = _state(problem, model, theta + step_t, q_fit[:, ind] + step_q, ind, q_fit[0]).cost
    assert after >= state.cost * (1 - 1e-7), (state.cost, after)
