"""The compiled whole-body core (atlas_env.controller._core) against the Python reference.

The Python reference of the seam (``whole_body.WholeBodyQP``: MomentumQP, the joint-limit bounds, the contact
wrench matrix, inverse dynamics with the feet's wrenches) is fed the same arrays as ``WholeBodyCore.solve``,
tick after tick, each keeping its own warm start. Both run proxsuite's dense solver with the same settings, the
Python one through proxsuite's module and the compiled one built into the core; they agree to about
1e-13 relative on these problems, and the tests hold them to 1e-9.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from atlas_env.controller._core import WholeBodyCore
from atlas_env.controller.balance import BalanceConfig
from atlas_env.controller.contacts import contact_wrench_matrix, friction_pyramid_basis, point_forces
from atlas_env.controller.dynamics import compute_terms, gravity_wrench
from atlas_env.controller.qp import QPSettings, joint_limit_acceleration_bounds
from atlas_env.controller.whole_body import WholeBodyQP
from atlas_env.robot import ATLAS_MJCF, FOOT_FRAMES, JOINT_NAMES, SIDES

sys.path.insert(0, str(Path(__file__).resolve().parent))
import core_inputs  # noqa: E402

MU = BalanceConfig().friction_coefficient
RTOL = 1e-9
N_RHO = 32


@pytest.fixture(scope="module")
def recorded():
    return core_inputs.load()


def make_core(settings: QPSettings = QPSettings()) -> WholeBodyCore:
    return WholeBodyCore(str(ATLAS_MJCF), settings, MU)


class PythonReference:
    """The readable reference of the seam (``WholeBodyQP``) over the same inputs as the core."""

    def __init__(self, robot, settings: QPSettings = QPSettings()):
        self.whole_body = WholeBodyQP(robot, settings, MU)
        self.qp = self.whole_body.qp

    def solve(self, t: dict) -> dict:
        sol = self.whole_body.solve(**t)
        return dict(vdot=sol.vdot, rho=sol.rho, contact_forces=sol.contact_forces, joint_torque=sol.joint_torque,
                    base_residual=sol.base_residual, solved=sol.solved, iterations=sol.iterations,
                    newton_euler_residual=sol.newton_euler_residual)


def relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(a).max(), 1e-12))


def assert_equivalent(reference: PythonReference, core: WholeBodyCore, ticks: list[dict], rtol: float = RTOL,
                      same_iterations: bool = True) -> dict[str, float]:
    """Both over the ticks in order; returns the largest relative differences, and the largest relative
    difference of the QP's cost at the two solutions (``cost``, evaluated on the reference's H and g)."""
    worst: dict[str, float] = {}
    for i, t in enumerate(ticks):
        expected, got = reference.solve(t), core.solve(**t)
        assert got.solved == expected["solved"], f"tick {i}"
        if same_iterations:
            assert got.iterations == expected["iterations"], f"tick {i}"
        for key in ("vdot", "rho", "contact_forces", "joint_torque"):
            d = relative_difference(expected[key], getattr(got, key))
            worst[key] = max(worst.get(key, 0.0), d)
            assert d <= rtol, f"tick {i}: {key} differs by {d:.3g} relative"
        # the floating-base rows are ~0: compared on the scale of the joint torques
        scale = np.abs(expected["joint_torque"]).max()
        np.testing.assert_allclose(got.base_residual, expected["base_residual"], rtol=0, atol=rtol * scale)
        assert got.newton_euler_residual == pytest.approx(expected["newton_euler_residual"], rel=1e-3, abs=1e-8)
        costs = [reference.qp.cost(expected["vdot"], expected["rho"]), reference.qp.cost(got.vdot, got.rho)]
        worst["cost"] = max(worst.get("cost", 0.0), abs(costs[1] - costs[0]) / max(abs(costs[0]), 1e-12))
    return worst


def test_core_loads_the_same_model_as_python(robot):
    core = make_core()
    assert (core.nq, core.nv) == (robot.nq, robot.nv) == (37, 36)
    assert tuple(core.joint_names) == JOINT_NAMES
    np.testing.assert_array_equal(core.position_lower, robot.position_lower)
    np.testing.assert_array_equal(core.position_upper, robot.position_upper)
    assert core.total_mass == pytest.approx(robot.total_mass, rel=1e-15)
    np.testing.assert_array_equal(core.friction_basis, friction_pyramid_basis(MU))


@pytest.mark.parametrize("scenario", ["stand", "walk"])
def test_recorded_ticks_equal_the_python_reference(robot, recorded, scenario):
    ticks = recorded[scenario]
    assert_equivalent(PythonReference(robot), make_core(), ticks)
    if scenario == "walk":  # the window holds single and double support
        assert {t["in_contact"] for t in ticks} >= {(True, True), (True, False)} or \
            {t["in_contact"] for t in ticks} >= {(True, True), (False, True)}


def random_ticks(robot, recorded, count: int, seed: int) -> list[dict]:
    """States near the recorded ones (joints, base attitude, velocities perturbed), their terms from
    Pinocchio, random task rows and random contact combinations."""
    rng = np.random.default_rng(seed)
    data = robot.model.createData()
    base = recorded["walk"] + recorded["stand"]
    frames = tuple(FOOT_FRAMES[s] for s in SIDES)
    ticks = []
    for i in range(count):
        t = base[rng.integers(len(base))]
        q, v = t["q"].copy(), t["v"] + rng.normal(0.0, 0.3, robot.nv)
        q[7:] = np.clip(q[7:] + rng.normal(0.0, 0.1, robot.nv - 6), robot.position_lower, robot.position_upper)
        q[3:7] += rng.normal(0.0, 0.05, 4)
        q[3:7] /= np.linalg.norm(q[3:7])
        terms = compute_terms(robot, data, q, v, frames)
        k = int(rng.integers(12, 40))
        ticks.append(dict(
            q=q, v=v, task_jacobian=rng.normal(size=(k, robot.nv)), task_target=rng.normal(0.0, 5.0, k),
            task_weight=rng.uniform(0.1, 100.0, k), centroidal_map=terms.centroidal_map,
            centroidal_drift=terms.centroidal_drift,
            contact_points=np.concatenate([terms.contact_points[s] for s in SIDES]), com=terms.com,
            in_contact=[(True, True), (True, False), (False, True)][rng.integers(3)],
            foot_jacobians=np.stack([terms.frames[f].jacobian for f in frames]),
            foot_positions=np.stack([terms.frames[f].position for f in frames])))
    return ticks


def test_random_states_equal_the_python_reference_to_the_solver_tolerance(robot, recorded):
    """Random tasks make worse-conditioned QPs than the controller's: there the rounding of proxsuite's
    AVX-512 Python module and of the core's own build (baseline x86-64) can end the iterations one or two
    steps apart, and the solutions differ within the band of eps_abs (measured: up to 2e-5 relative),
    while the costs they reach agree far closer."""
    worst = assert_equivalent(PythonReference(robot), make_core(), random_ticks(robot, recorded, 60, seed=7),
                              rtol=1e-4, same_iterations=False)
    print({k: f"{v:.2g}" for k, v in worst.items()})
    assert worst["cost"] <= 1e-6


def test_compiled_solution_satisfies_newton_euler_and_the_friction_pyramid(robot, recorded):
    core = make_core()
    settings = QPSettings()
    basis = friction_pyramid_basis(MU)
    gravity = gravity_wrench(robot.total_mass)
    for t in recorded["walk"] + random_ticks(robot, recorded, 20, seed=3):
        r = core.solve(**t)
        assert r.solved
        wrench = contact_wrench_matrix(t["contact_points"], t["com"], basis)
        ne = t["centroidal_map"] @ r.vdot - wrench @ r.rho - (gravity - t["centroidal_drift"])
        assert np.linalg.norm(ne) < 1e-4 * robot.total_mass
        assert r.newton_euler_residual == pytest.approx(np.linalg.norm(ne), rel=1e-6, abs=1e-9)
        np.testing.assert_allclose(r.contact_forces, point_forces(r.rho, basis), rtol=1e-12, atol=1e-9)
        for side, touching in enumerate(t["in_contact"]):
            rho = r.rho[16 * side:16 * side + 16]
            forces = r.contact_forces[4 * side:4 * side + 4]
            if touching:
                assert rho.min() >= settings.rho_min_n - 1e-4 and rho.max() <= settings.rho_max_n + 1e-4
                # the pyramid spanned by (+-mu, 0, 1) and (0, +-mu, 1): |fx| + |fy| <= mu fz
                assert np.all(np.abs(forces[:, 0]) + np.abs(forces[:, 1]) <= MU * forces[:, 2] + 1e-9)
            else:
                # a foot not in contact has no variables in the QP: exactly no force
                assert not rho.any() and not forces.any()
        # the QP's accelerations and forces agree with the full dynamics: floating-base rows ~0
        assert np.linalg.norm(r.base_residual[:3]) < 1.0 and np.linalg.norm(r.base_residual[3:]) < 1.0
        lower, upper = joint_limit_acceleration_bounds(t["q"][7:], t["v"][6:], robot.position_lower,
                                                       robot.position_upper, settings)
        assert np.all(r.vdot[6:] >= lower - 1e-4) and np.all(r.vdot[6:] <= upper + 1e-4)


def test_failed_solve_falls_back_like_the_python_reference(robot, recorded):
    """One iteration cannot converge: both return the previous solution, say so, and restart cold."""
    ticks = recorded["walk"][:6]
    good = QPSettings()
    core, reference = make_core(good), PythonReference(robot, good)
    for t in ticks[:3]:
        previous, expected = core.solve(**t), reference.solve(t)
    starved = QPSettings(max_iter=1)
    core_starved, reference_starved = make_core(starved), PythonReference(robot, starved)
    first = core_starved.solve(**ticks[0])
    assert not first.solved and first.status == "PROXQP_MAX_ITER_REACHED" and first.iterations == 0
    assert not reference_starved.solve(ticks[0])["solved"]
    np.testing.assert_array_equal(first.vdot, np.zeros(robot.nv))  # nothing before: zeros, as in Python
    # a good core keeps its last solution when one tick fails: the fallback returns it unchanged
    # finite inputs whose cost overflows: H is inf
    bad = dict(ticks[3], task_jacobian=ticks[3]["task_jacobian"] * 10.0, task_weight=np.full(len(ticks[3]["task_weight"]), 1e308))
    fallback = core.solve(**bad)
    assert not fallback.solved and fallback.status == "NON_FINITE_PROBLEM"
    np.testing.assert_array_equal(fallback.vdot, previous.vdot)
    np.testing.assert_array_equal(fallback.rho, previous.rho)
    with np.errstate(over="ignore", invalid="ignore"):
        assert reference.solve(bad)["solved"] is False
    # and it recovers on the next tick, from a cold start, as the reference does
    assert_equivalent(reference, core, ticks[4:])


def test_reset_forgets_the_previous_solution_like_the_python_reference(robot, recorded):
    ticks = recorded["stand"][:5]
    core, reference = make_core(), PythonReference(robot)
    assert_equivalent(reference, core, ticks)
    core.reset()
    reference.qp.reset()
    # the rho rate term now pulls towards zero again, and both solvers start cold
    assert_equivalent(reference, core, ticks[:2])


def test_a_reset_core_solves_as_a_new_one_bit_for_bit(recorded):
    """An episode after reset does not depend on the one before: the warm start is gone with the rho."""
    ticks = recorded["walk"][:8]
    used, fresh = make_core(), make_core()
    for t in ticks:
        used.solve(**t)
    used.reset()
    for t in ticks[:3]:
        a, b = used.solve(**t), fresh.solve(**t)
        assert a.iterations == b.iterations
        for key in ("vdot", "rho", "joint_torque"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


def full_problem_solution(robot, t: dict, settings: QPSettings, rho_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The QP with all 32 rho as variables, a foot not in contact bounded to 0 <= rho <= 0, the rate term
    pulling towards ``rho_prev`` (32,), solved cold and tightly: the problem the reduced QP must have the
    solution of."""
    import proxsuite

    nv = robot.nv
    n = nv + N_RHO
    weighted = t["task_jacobian"] * t["task_weight"][:, None]
    h = np.zeros((n, n))
    h[:nv, :nv] = weighted.T @ t["task_jacobian"] + settings.vdot_weight * np.eye(nv)
    h[nv:, nv:] = (settings.rho_weight + settings.rho_rate_weight) * np.eye(N_RHO)
    g = np.concatenate([-(weighted.T @ t["task_target"]), -settings.rho_rate_weight * rho_prev])
    wrench = contact_wrench_matrix(t["contact_points"], t["com"], friction_pyramid_basis(MU))
    a_eq = np.hstack([t["centroidal_map"], -wrench])
    b_eq = gravity_wrench(robot.total_mass) - t["centroidal_drift"]
    active = np.repeat(np.asarray(t["in_contact"]), N_RHO // 2)
    joints = joint_limit_acceleration_bounds(t["q"][7:], t["v"][6:], robot.position_lower, robot.position_upper,
                                             settings)
    lower = np.concatenate([np.full(6, -1e8), joints[0], np.where(active, settings.rho_min_n, 0.0)])
    upper = np.concatenate([np.full(6, 1e8), joints[1], np.where(active, settings.rho_max_n, 0.0)])
    qp = proxsuite.proxqp.dense.QP(n, 6, 0, True)
    qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.max_iter = 1e-10, 0.0, 1000
    qp.init(h, g, a_eq, b_eq, None, None, None, lower, upper)
    qp.solve()
    assert qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    return qp.results.x[:nv], qp.results.x[nv:]


def test_the_reduced_qp_has_the_full_problems_solution(robot, recorded):
    """Leaving a lifted foot's rho out of the QP changes the problem's size, not its solution: the recorded
    walk's ticks in order (double support, then single), the core warm-started and its rate term pulling
    towards its previous rho, against the full problem with the same previous rho solved cold and tightly."""
    settings = QPSettings()
    core = make_core(settings)
    rho_prev = np.zeros(N_RHO)
    checked = []
    for i, t in enumerate(recorded["walk"]):
        r = core.solve(**t)
        assert r.solved
        if i % 4 == 0:
            vdot, rho = full_problem_solution(robot, t, settings, rho_prev)
            where = f"tick {i}, in contact {t['in_contact']}"
            np.testing.assert_allclose(r.rho, np.maximum(rho, 0.0), rtol=0, atol=2e-4 * np.abs(rho).max(),
                                       err_msg=where)
            np.testing.assert_allclose(r.vdot, vdot, rtol=0, atol=1e-6 * np.abs(vdot).max(), err_msg=where)
            checked.append(t["in_contact"])
        rho_prev = r.rho
    assert set(checked) >= {(True, True), (True, False)} or set(checked) >= {(True, True), (False, True)}


def test_contact_switches_both_ways_equal_the_python_reference(robot, recorded):
    """Touchdowns and lift-offs back and forth, a set of feet met again after another (the Python reference
    keeps each set's arrays), and no foot at all: the same solutions and iterations as the reference."""
    walk = recorded["walk"]
    double = [t for t in walk if t["in_contact"] == (True, True)]
    single = [t for t in walk if t["in_contact"] != (True, True)]
    flight = dict(single[0], in_contact=(False, False))
    mirrored = dict(single[1], in_contact=tuple(not c for c in single[1]["in_contact"]))
    ticks = double[:3] + single[:3] + double[3:6] + [flight] + single[3:6] + [mirrored] + double[6:8]
    assert_equivalent(PythonReference(robot), make_core(), ticks)


def test_a_non_finite_input_leaves_both_solvers_as_they_were(robot, recorded):
    """The compiled core rejects a NaN at its boundary, before anything runs; the reference returns the previous
    solution without touching its solver either: the ticks after it are the same in both."""
    from atlas_env.controller.whole_body import make_whole_body_qp

    ticks = recorded["walk"][30:46]  # a lift-off among them (the 9th), after the NaN
    assert ticks[3]["in_contact"] == ticks[4]["in_contact"] != ticks[8]["in_contact"]
    python, compiled = (make_whole_body_qp(core, robot, QPSettings(), MU) for core in ("python", "compiled"))
    bad = dict(ticks[4], task_target=np.full(len(ticks[4]["task_target"]), np.nan))
    for i, t in enumerate(ticks[:4] + [bad] + ticks[4:]):
        a, b = python.solve(**t), compiled.solve(**t)
        assert a.solved == b.solved and a.iterations == b.iterations, f"tick {i}"
        assert a.status == b.status, f"tick {i}"
        assert relative_difference(a.rho, b.rho) <= RTOL and relative_difference(a.vdot, b.vdot) <= RTOL, f"tick {i}"


_DETERMINISM_SCRIPT = textwrap.dedent("""
    import hashlib, sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    import core_inputs
    from atlas_env.controller._core import WholeBodyCore
    from atlas_env.controller.qp import QPSettings
    from atlas_env.robot import ATLAS_MJCF
    core = WholeBodyCore(str(ATLAS_MJCF), QPSettings(), {mu!r})
    digest = hashlib.sha256()
    runs = core_inputs.load()
    for t in runs["stand"] + runs["walk"]:
        # a view at an odd offset: the core copies its inputs, so alignment cannot change the rounding
        q = np.concatenate([[0.0], t["q"]])[1:]
        r = core.solve(**dict(t, q=q))
        for a in (r.vdot, r.rho, r.contact_forces, r.joint_torque, r.base_residual):
            digest.update(np.ascontiguousarray(a).tobytes())
        digest.update(str(r.iterations).encode())
    print(digest.hexdigest())
""")


@pytest.mark.slow  # (fresh processes, about 4 s; the whole suite runs it)
def test_compiled_core_is_bit_identical_across_processes():
    script = _DETERMINISM_SCRIPT.format(tests=str(Path(__file__).resolve().parent), mu=MU)
    digests = [subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
               for _ in range(2)]
    assert digests[0] == digests[1] and len(digests[0].strip()) == 64


def _bad_arguments(t: dict):
    yield "q", t["q"][:-1]
    yield "v", np.zeros((36, 1))
    yield "task_jacobian", t["task_jacobian"][:, :-1]
    yield "task_target", t["task_target"][:-1]
    yield "task_weight", np.append(t["task_weight"], 1.0)
    yield "centroidal_map", t["centroidal_map"].T
    yield "centroidal_drift", np.zeros(5)
    yield "contact_points", t["contact_points"][:4]
    yield "com", np.zeros(2)
    yield "foot_jacobians", t["foot_jacobians"][0]
    yield "foot_positions", np.zeros(3)
    yield "q", "not an array"
    yield "in_contact", (True,)
    yield "in_contact", (1, 0)
    yield "in_contact", True


@pytest.mark.parametrize("case", range(15))
def test_wrong_shapes_are_value_errors_naming_the_argument(recorded, case):
    t = recorded["walk"][0]
    name, value = list(_bad_arguments(t))[case]
    core = make_core()
    with pytest.raises(ValueError, match=name):
        core.solve(**dict(t, **{name: value}))
    assert core.solve(**t).solved  # and the core still works


@pytest.mark.parametrize("name", ["q", "v", "task_jacobian", "task_target", "task_weight", "centroidal_map",
                                  "centroidal_drift", "contact_points", "com", "foot_jacobians", "foot_positions"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_and_inf_are_value_errors_naming_the_argument(recorded, name, bad):
    t = recorded["walk"][0]
    value = np.array(t[name], dtype=float)
    value.reshape(-1)[value.size // 2] = bad
    with pytest.raises(ValueError, match=f"{name} contains NaN or inf"):
        make_core().solve(**dict(t, **{name: value}))


def test_lists_and_non_contiguous_arrays_are_accepted(recorded):
    t = recorded["walk"][0]
    expected = make_core().solve(**t)
    converted = dict(t, q=t["q"].tolist(), task_jacobian=np.asfortranarray(t["task_jacobian"]),
                     com=np.repeat(t["com"], 2)[::2], in_contact=list(t["in_contact"]))
    np.testing.assert_array_equal(make_core().solve(**converted).vdot, expected.vdot)


def test_bad_construction_is_a_value_error():
    with pytest.raises(ValueError, match="friction_coefficient"):
        WholeBodyCore(str(ATLAS_MJCF), QPSettings(), 0.0)
    with pytest.raises(ValueError, match="max_iter"):
        WholeBodyCore(str(ATLAS_MJCF), QPSettings(max_iter=0), MU)
    with pytest.raises(ValueError, match="eps_abs"):
        WholeBodyCore(str(ATLAS_MJCF), QPSettings(eps_abs=float("nan")), MU)
    with pytest.raises(ValueError, match="mjcf_path"):
        WholeBodyCore("/nonexistent/atlas.xml", QPSettings(), MU)


def test_terms_equal_compute_terms(robot, recorded):
    """Stage 1b: the Pinocchio terms of dynamics.compute_terms, from the core (the same libpinocchio)."""
    frames = ("l_foot", "r_foot", "pelvis", "utorso", "l_palm", "head")
    data = robot.model.createData()
    core = make_core()
    states = [(t["q"], t["v"]) for t in recorded["walk"][::10]]
    states += [(t["q"], t["v"]) for t in random_ticks(robot, recorded, 10, seed=5)]
    for q, v in states:
        expected, got = compute_terms(robot, data, q, v, frames), core.terms(q, v, frames)
        for key in ("com", "com_velocity", "momentum", "centroidal_map", "centroidal_drift"):
            np.testing.assert_allclose(getattr(got, key), getattr(expected, key), rtol=0,
                                       atol=1e-12 * max(1.0, np.abs(getattr(expected, key)).max()), err_msg=key)
        for i, name in enumerate(frames):
            f = expected.frames[name]
            for key, value in (("frame_positions", f.position), ("frame_rotations", f.rotation),
                               ("frame_velocities", f.velocity), ("frame_jacobians", f.jacobian),
                               ("frame_drifts", f.drift)):
                np.testing.assert_allclose(getattr(got, key)[i], value, rtol=0,
                                           atol=1e-12 * max(1.0, np.abs(value).max()), err_msg=f"{name} {key}")


def test_terms_bad_input_is_a_value_error(recorded):
    t = recorded["walk"][0]
    core = make_core()
    with pytest.raises(ValueError, match="unknown frame 'l_fot'"):
        core.terms(t["q"], t["v"], ("l_fot",))
    with pytest.raises(ValueError, match="frame_names"):
        core.terms(t["q"], t["v"], "l_foot")
    with pytest.raises(ValueError, match="q contains NaN"):
        core.terms(np.full(37, np.nan), t["v"], ("l_foot",))
    with pytest.raises(ValueError, match="v must have shape"):
        core.terms(t["q"], t["v"][:-1], ("l_foot",))
