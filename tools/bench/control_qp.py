#!/usr/bin/env python3
"""Peer of `apprentice bench control`: solves the controller's exported QPs with qpsolvers
(OSQP and proxqp) and with proxsuite's dense ProxQP directly, timing each solve.

Input (argv[1], JSON): {"repeat": R, "eps": e, "problems": [{"n", "p_diag", "a_eq", "b_eq",
"g", "h", "x", "x_ours"}]} with row-major matrices: min 1/2 x'Px s.t. A_eq x = b_eq, G x <= h
(P diagonal, q = 0); "x" is Clarabel's solution of it, "x_ours" the controller's default
backend's (the active-set solver). Output (stdout, JSON): versions, per peer the list of solve
times (s) and the largest distance of its solution from each of the two, infinity norm.
"""

import json
import sys
import time
import warnings

import numpy as np
import osqp
import proxsuite
import qpsolvers
import scipy
import scipy.sparse as sp


def unpack(p):
    n = p["n"]
    P = np.diag(np.asarray(p["p_diag"], dtype=float))
    q = np.zeros(n)
    A = np.asarray(p["a_eq"], dtype=float).reshape(-1, n)
    b = np.asarray(p["b_eq"], dtype=float)
    G = np.asarray(p["g"], dtype=float).reshape(-1, n)
    h = np.asarray(p["h"], dtype=float)
    return P, q, A, b, G, h, (np.asarray(p["x"], dtype=float), np.asarray(p["x_ours"], dtype=float))


def main():
    job = json.load(open(sys.argv[1]))
    repeat = int(job["repeat"])
    eps = float(job["eps"])
    probs = [unpack(p) for p in job["problems"]]
    out = {
        "qpsolvers": qpsolvers.__version__,
        "osqp": osqp.__version__,
        "proxsuite": proxsuite.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
    }

    def run(name, solve):
        times, err, err_ours, failed = [], 0.0, 0.0, 0
        for P, q, A, b, G, h, (x_ref, x_ours) in probs:
            x = None
            for _ in range(repeat):
                t0 = time.perf_counter()
                x = solve(P, q, A, b, G, h)
                times.append(time.perf_counter() - t0)
            if x is None:
                failed += 1
            else:
                err = max(err, float(np.max(np.abs(x - x_ref))))
                err_ours = max(err_ours, float(np.max(np.abs(x - x_ours))))
        out[name] = {
            "times_s": times,
            "max_abs_diff": err,
            "max_abs_diff_ours": err_ours,
            "failed": failed,
        }

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # qpsolvers converts the dense matrices to CSC for OSQP inside the call; the sparse
        # matrices are handed to it here so that conversion is not in the time.
        sparse = [
            (sp.csc_matrix(P), q, sp.csc_matrix(A), b, sp.csc_matrix(G), h, x)
            for P, q, A, b, G, h, x in probs
        ]
        dense = probs
        probs = sparse
        run(
            "qpsolvers_osqp",
            lambda P, q, A, b, G, h: qpsolvers.solve_qp(
                P, q, G, h, A, b, solver="osqp", eps_abs=eps, eps_rel=eps, polish=True,
                verbose=False,
            ),
        )
        probs = dense
        run(
            "qpsolvers_proxqp",
            lambda P, q, A, b, G, h: qpsolvers.solve_qp(
                P, q, G, h, A, b, solver="proxqp", eps_abs=eps, eps_rel=0.0, verbose=False,
            ),
        )

        def proxqp_dense(P, q, A, b, G, h):
            n, neq, nin = P.shape[0], A.shape[0], G.shape[0]
            qp = proxsuite.proxqp.dense.QP(n, neq, nin)
            qp.settings.eps_abs = eps
            qp.settings.eps_rel = 0.0
            qp.settings.verbose = False
            qp.init(P, q, A, b, G, np.full(nin, -1e20), h)
            qp.solve()
            return qp.results.x

        run("proxqp_dense", proxqp_dense)
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
