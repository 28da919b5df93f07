"""The momentum-based whole-body QP, solved with proxsuite (dense, warm-started).

Decision variables ``x = [vdot (nv); rho of the feet in contact]``: 4 contact points per foot, 4 friction
pyramid basis vectors each. A foot not in contact has no force, so its 16 coefficients are left out of the
problem rather than bounded to 0 (in single support the QP has 52 variables instead of 68). The solver is
warm-started from its previous result while the set of feet in contact stays the same, and starts cold at
each touchdown and lift-off (a problem of another size) and after a reset.

    min  sum_i w_i |J_i vdot - p_i|^2 + w_vdot |vdot|^2 + w_rho |rho|^2 + w_drho |rho - rho_prev|^2
    s.t. A vdot - Q rho = W_g - Adot v          (Newton-Euler, 6 rows, a hard equality)
         rho_min <= rho <= rho_max  (the feet in contact; the others' rho are 0, not variables)
         |vdot_joint| <= max_joint_acceleration, and no joint reaches its range's end within
         ``joint_limit_horizon_s`` (the bound 2 (q_max - q - v T) / T^2, and its twin at q_min)

Newton-Euler is a hard equality here (the reference weights it at 150 instead; both behaved the same on
these machines). It is always feasible: the floating-base block of A is the body's composite inertia, so
any joint acceleration and any admissible rho have a base acceleration that satisfies it. If proxsuite
still fails (NaN input, iteration limit), :meth:`MomentumQP.solve` returns the previous solution and
says so (``solved`` False, ``status`` the reason); NaNs never leave this module. The controller counts
such failures and stops with :class:`QPFailure` after too many in a row.
"""

from __future__ import annotations

from dataclasses import dataclass

import math
import time

import numpy as np
import proxsuite

from .config_io import ConfigIO


@dataclass(frozen=True)
class QPSettings(ConfigIO):
    vdot_weight: float = 0.005
    rho_weight: float = 1e-5
    rho_rate_weight: float = 1e-4
    rho_min_n: float = 4.0  # per basis vector, for points in contact (the reference's value)
    rho_max_n: float = 3000.0
    max_joint_acceleration: float = 200.0  # rad/s^2
    joint_limit_horizon_s: float = 0.08  # joint accelerations keep q within its range over this horizon
    eps_abs: float = 1e-6
    max_iter: int = 200


@dataclass(frozen=True)
class QPSolution:
    vdot: np.ndarray
    rho: np.ndarray
    solved: bool  # False: the previous solution was reused (the safe fallback)
    iterations: int
    newton_euler_residual: float  # |A vdot - Q rho - (W_g - Adot v)|
    # the solver's status ("PROXQP_SOLVED", ...), "non-finite input" or "non-finite problem"
    status: str = "not solved yet"


_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_SOLVED_NAME = _SOLVED.name


class QPFailure(RuntimeError):
    """The QP failed too many QP ticks in a row (the controller's ``max_consecutive_qp_failures``)."""

    def __init__(self, time_s: float, status: str, consecutive: int):
        super().__init__(f"the whole-body QP failed {consecutive} QP ticks in a row at t = {time_s:.3f} s "
                         f"(solver status {status})")
        self.time_s, self.status, self.consecutive = time_s, status, consecutive


class _ContactSetProblem:
    """The QP's arrays for one set of active basis vectors: x = [vdot; rho of the active vectors]."""

    def __init__(self, nv: int, columns: np.ndarray, settings: QPSettings):
        self.columns = columns  # the active basis vectors' indices in the full rho
        m = len(columns)
        n = nv + m
        self.h = np.zeros((n, n))
        self.g = np.zeros(n)
        self.a_eq = np.zeros((6, n))
        self.lower = np.empty(n)
        self.upper = np.empty(n)
        self.lower[:6], self.upper[:6] = -1e8, 1e8  # floating base: free (the joints' bounds: each solve's)
        self.lower[nv:], self.upper[nv:] = settings.rho_min_n, settings.rho_max_n
        # The rho block of the cost is constant: written once.
        self.h[nv:, nv:] = np.diag(np.full(m, settings.rho_weight + settings.rho_rate_weight))
        self.h_vdot_diagonal = self.h.reshape(-1)[:nv * (n + 1):n + 1]  # a view of the vdot block's diagonal


class MomentumQP:
    def __init__(self, nv: int, n_rho: int, settings: QPSettings = QPSettings()):
        self.nv, self.n_rho, self.settings = nv, n_rho, settings
        self._problems: dict[bytes, _ContactSetProblem] = {}
        self._problem: _ContactSetProblem | None = None
        self._key = b""
        self._qp = None  # made at the first solve of a problem, and again after each cold start
        self.reset()

    def reset(self) -> None:
        self.last_assembly_s = self.last_solve_s = 0.0
        self._previous = QPSolution(np.zeros(self.nv), np.zeros(self.n_rho), False, 0, 0.0)
        self._cold_start()

    @property
    def previous(self) -> QPSolution:
        return self._previous

    def solve(self, task_jacobian: np.ndarray, task_target: np.ndarray, task_weight: np.ndarray,
              centroidal_map: np.ndarray, centroidal_drift: np.ndarray, gravity_wrench: np.ndarray,
              wrench_matrix: np.ndarray, rho_active: np.ndarray,
              joint_acc_bounds: tuple[np.ndarray, np.ndarray] | None = None) -> QPSolution:
        """Assemble and solve. The stacked task rows ``task_jacobian`` (k, nv) ``vdot = task_target`` (k,)
        with weights (k,) (:func:`~atlas_env.controller.tasks.stack_tasks`); ``wrench_matrix`` Q
        (6, n_rho); ``rho_active`` (n_rho,) bool (the compiled core knows only a foot's 16 together);
        ``joint_acc_bounds`` (lower, upper) for the joints, e.g. from :func:`joint_limit_acceleration_bounds`
        (None: +-``max_joint_acceleration``). A solved QP's rho has all n_rho entries, 0 for the inactive
        ones; a failed one returns the previous solution as it was.

        A non-finite input returns the previous solution and leaves the solver as it was (the compiled
        core rejects such input at its boundary, before anything runs); a problem that still overflows
        when assembled, or a failed solve, also makes the next solve start cold."""
        t0 = time.perf_counter()
        s, nv = self.settings, self.nv
        inputs = (task_jacobian, task_target, task_weight, centroidal_map, centroidal_drift, gravity_wrench,
                  wrench_matrix) + (tuple(joint_acc_bounds) if joint_acc_bounds is not None else ())
        if not all(np.isfinite(a).all() for a in inputs):
            prev = self._previous
            return QPSolution(prev.vdot, prev.rho, False, 0, prev.newton_euler_residual, "non-finite input")
        p = self._select(rho_active)
        jac, target, weight = task_jacobian, task_target, task_weight
        weighted = jac * weight[:, None]
        h, g = p.h, p.g
        h_v = h[:nv, :nv]  # written in place (a view): no temporary (nv, nv) to copy in
        np.matmul(weighted.T, jac, out=h_v)
        p.h_vdot_diagonal += s.vdot_weight
        np.negative(weighted.T @ target, out=g[:nv])
        np.multiply(self._previous.rho[p.columns], -s.rho_rate_weight, out=g[nv:])
        p.a_eq[:, :nv] = centroidal_map
        np.negative(wrench_matrix[:, p.columns], out=p.a_eq[:, nv:])
        b_eq = gravity_wrench - centroidal_drift
        if joint_acc_bounds is None:
            p.lower[6:nv], p.upper[6:nv] = -s.max_joint_acceleration, s.max_joint_acceleration
        else:
            p.lower[6:nv], p.upper[6:nv] = joint_acc_bounds

        t1 = time.perf_counter()
        self.last_assembly_s = t1 - t0
        # Finite inputs may still overflow in products: one sum of the arrays' sums is then non-finite.
        if not math.isfinite(np.add.reduce(h_v, None) + np.add.reduce(g) + np.add.reduce(p.a_eq, None)
                             + np.add.reduce(b_eq)):
            return self._fallback("non-finite problem")
        if self._qp is None:
            self._qp = _make_solver(nv + len(p.columns), s)
            self._qp.init(h, g, p.a_eq, b_eq, None, None, None, p.lower, p.upper)
        else:
            self._qp.update(H=h, g=g, A=p.a_eq, b=b_eq, l_box=p.lower, u_box=p.upper,
                            update_preconditioner=False)
        self._qp.solve()
        self.last_solve_s = time.perf_counter() - t1
        results = self._qp.results  # (each attribute of the solver is a binding call)
        info, x = results.info, results.x
        if info.status != _SOLVED:
            return self._fallback(info.status.name)
        if not math.isfinite(np.add.reduce(x)):
            return self._fallback("non-finite solution")
        vdot = x[:nv].copy()
        rho = np.zeros(self.n_rho)
        rho[p.columns] = np.maximum(x[nv:], 0.0)
        r = centroidal_map @ vdot - wrench_matrix @ rho - b_eq
        residual = math.sqrt(float(r @ r))
        self._previous = QPSolution(vdot, rho, True, int(info.iter), residual, _SOLVED_NAME)
        return self._previous

    def cost(self, vdot: np.ndarray, rho: np.ndarray) -> float:
        """The last assembled problem's cost ``x^T H x / 2 + g^T x`` at (vdot, rho (n_rho,))."""
        p = self._problem
        if p is None:
            raise RuntimeError("cost before the first solve")
        x = np.concatenate([vdot, rho[p.columns]])
        return float(0.5 * x @ p.h @ x + p.g @ x)

    def _select(self, rho_active: np.ndarray) -> _ContactSetProblem:
        """The problem of the active basis vectors; a new set (a touchdown or a lift-off) starts the solver
        cold, since the previous solution belongs to a problem of another size. Each set's arrays are kept:
        every solve rewrites all but their constant parts."""
        key = np.asarray(rho_active, dtype=bool).tobytes()
        if key != self._key:
            problem = self._problems.get(key)
            if problem is None:
                if len(key) != self.n_rho:
                    raise ValueError(f"rho_active must have {self.n_rho} entries, got {len(key)}")
                columns = np.flatnonzero(np.frombuffer(key, dtype=bool))
                problem = self._problems[key] = _ContactSetProblem(self.nv, columns, self.settings)
            self._problem, self._key = problem, key
            self._cold_start()
        return self._problem

    def _cold_start(self) -> None:
        self._qp = None

    def _fallback(self, status: str) -> QPSolution:
        prev = self._previous
        # A solver failure invalidates the warm start; start cold next time.
        self._cold_start()
        return QPSolution(prev.vdot, prev.rho, False, 0, prev.newton_euler_residual, status)


def joint_limit_acceleration_bounds(q: np.ndarray, v: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                                    settings: QPSettings) -> tuple[np.ndarray, np.ndarray]:
    """Joint acceleration bounds that stop each joint before its range's end within the horizon T.

    Constant acceleration a over T from (q, v) ends at q + v T + a T^2 / 2; keep that in [lower, upper].
    A joint already beyond its end is pushed back (the bounds stay ordered, so the QP stays feasible).
    """
    horizon = settings.joint_limit_horizon_s
    a_max = settings.max_joint_acceleration
    # Both ends in one (2, n) array, in place: a few calls on it instead of the same ones per end.
    b = np.empty((2, len(q)))
    np.subtract(lower, q, out=b[0])
    np.subtract(upper, q, out=b[1])
    b -= v * horizon
    b *= 2.0
    b /= horizon**2
    np.maximum(b, -a_max, out=b)  # clip in place (cheaper than np.clip)
    np.minimum(b, a_max, out=b)
    return np.minimum(b[0], b[1]), np.maximum(b[0], b[1])


def _make_solver(n: int, settings: QPSettings):
    qp = proxsuite.proxqp.dense.QP(n, 6, 0, True)
    qp.settings.eps_abs = settings.eps_abs
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = settings.max_iter
    qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    qp.settings.verbose = False
    return qp
