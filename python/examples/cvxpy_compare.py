"""The Section 2.5.1 robust MPC step solved by dmpc and by cvxpy, along one trajectory.

A control engineer's cvxpy version of the thesis's example: the double integrator
x+ = A x + B u + B w, |w| <= 0.3, |pos|, |vel|, |u| <= 1, horizon N = 10, terminal set
{0}, cost sum of x'x/1000 + 100 u^2. The tightening Y(j+1) = Y(j) ~ (C + D K) L(j) W
(eq. 2.8) is computed here by hand from the nilpotent K = [-1, -1.5] of the thesis,
not taken from dmpc, so the comparison checks dmpc's design as well as its solver.

Both solve the same problem at each state of one closed-loop trajectory (driven by
dmpc's inputs and seeded random disturbances). The first inputs must agree to 1e-6;
the step times are printed side by side. Run:

    make python && target/venv/bin/pip install cvxpy
    target/venv/bin/python python/examples/cvxpy_compare.py [--steps 60] [--seed 1]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import dmpc

SCENARIO = Path(__file__).resolve().parents[2] / "deploy" / "scenarios" / "robust-feasibility.toml"

A = np.array([[1.0, 1.0], [0.0, 1.0]])
B = np.array([[0.5], [1.0]])
C = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
D = np.array([[0.0], [0.0], [1.0]])
N = 10
W_BOUND = 0.3  # |w| <= 0.3, entering through B
K = np.array([[-1.0, -1.5]])  # poles of A + B K at 0 (Ackermann)
Q, R = 1e-3, 100.0


def tightened_bounds() -> np.ndarray:
    """Half-widths of the boxes Y(j), j = 0..N: row i loses max_w |(C + D K) L(j) B w|."""
    bounds = [np.ones(3)]
    L = np.eye(2)
    for _ in range(N):
        loss = np.abs((C + D @ K) @ L @ B).sum(axis=1) * W_BOUND
        bounds.append(bounds[-1] - loss)
        L = (A + B @ K) @ L
    return np.array(bounds)


def cvxpy_problem():
    import cvxpy as cp

    x0 = cp.Parameter(2)
    x = cp.Variable((N + 2, 2))
    u = cp.Variable((N + 1, 1))
    yb = tightened_bounds()
    cons = [x[0] == x0, x[N + 1] == 0]
    cost = 0
    for j in range(N + 1):
        cons.append(x[j + 1] == A @ x[j] + B @ u[j])
        y = C @ x[j] + D @ u[j]
        cons += [y <= yb[j], -y <= yb[j]]
        cost += Q * cp.sum_squares(x[j]) + R * cp.sum_squares(u[j])
    return cp.Problem(cp.Minimize(cost), cons), x0, u


def compare(steps: int = 60, seed: int = 1, verbose: bool = True) -> dict:
    """Runs the comparison; returns the largest input difference and the step times."""
    import cvxpy as cp

    design = dmpc.design(SCENARIO)
    # the hand-made tightening is the design's (Section 2.5.1's Y(1), Y(2))
    for j in range(N + 1):
        widths = [design.Y(j).support(e) for e in np.eye(3)]
        assert np.allclose(widths, tightened_bounds()[j], atol=1e-12), (j, widths)
    controller = dmpc.Controller(design)
    problem, x0, u = cvxpy_problem()
    rng = np.random.default_rng(seed)
    x = np.array([-0.6, 0.4])
    diffs, t_dmpc, t_solve, t_cvx = [], [], [], []
    for k in range(steps):
        t0 = time.perf_counter()
        u_dmpc, _, info = controller.step(x)
        t_dmpc.append(time.perf_counter() - t0)
        t_solve.append(info["solve_time_us"] * 1e-6)
        assert info["feasible"], (k, x, info)
        x0.value = x
        t0 = time.perf_counter()
        problem.solve(solver=cp.OSQP, eps_abs=1e-10, eps_rel=1e-10, max_iter=200000,
                      polishing=True, warm_start=True)
        t_cvx.append(time.perf_counter() - t0)
        assert problem.status == cp.OPTIMAL, (k, problem.status)
        diffs.append(float(np.abs(u.value[0] - u_dmpc).max()))
        w = rng.uniform(-W_BOUND, W_BOUND)
        x = A @ x + B @ u_dmpc + B[:, 0] * w
    out = {
        "steps": steps,
        "max_input_difference": max(diffs),
        "dmpc_step_us_median": statistics.median(t_dmpc) * 1e6,
        "dmpc_solve_us_median": statistics.median(t_solve) * 1e6,
        "cvxpy_osqp_step_us_median": statistics.median(t_cvx) * 1e6,
        "dmpc_solver": controller.solver,
    }
    if verbose:
        print(f"Section 2.5.1 robust MPC, {steps} steps along one trajectory (seed {seed})")
        print(f"  largest |u_dmpc - u_cvxpy|      {out['max_input_difference']:.2e}")
        print("  time per step, median (wall time of the Python call; dmpc's own solve inside it)")
        print(f"    dmpc ({out['dmpc_solver']})   {out['dmpc_step_us_median']:9.1f} us"
              f"   (solve {out['dmpc_solve_us_median']:.1f} us)")
        print(f"    cvxpy + OSQP         {out['cvxpy_osqp_step_us_median']:9.1f} us")
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--seed", type=int, default=1)
    a = parser.parse_args()
    out = compare(a.steps, a.seed)
    if out["max_input_difference"] > 1e-6:
        print("inputs differ by more than 1e-6", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
