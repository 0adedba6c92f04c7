#!/usr/bin/env python3
"""Pinocchio side of the apprentice-robot kinematics benchmark.

Run by `cargo bench -p apprentice-robot --bench kinematics` (which prints the comparison), or by
hand: .venv/bin/python tools/bench/robot_pinocchio.py [--robots-dir robots] [--quick]

Prints one JSON object: per-call nanoseconds for each robot and row, after subtracting the
Python-side cost of the binding calls a row makes (measured as the per-call time of
`pin.isNormalized(model, q)`, a binding call with the same argument conversions that does almost
no work), plus the raw times. The rows:
  fk       framesForwardKinematics(model, data, q)                                  1 call
  fk_jac   computeJointJacobians(model, data, q) + updateFramePlacements(model, data)
           + getFrameJacobian(model, data, frame, LOCAL_WORLD_ALIGNED)                3 calls
  com_jac  jacobianCenterOfMass(model, data, q)                                      1 call
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

CASES = [("iiwa14", "iiwa_link_ee", False), ("atlas", "l_hand_mount", True)]
CALLS = {"fk": 1, "fk_jac": 3, "com_jac": 1}
CONFIGS = 256


def best_ns(fn, configs, rounds, iters):
    best = float("inf")
    for _ in range(rounds):
        start = time.perf_counter_ns()
        for i in range(iters):
            fn(configs[i % CONFIGS])
        best = min(best, (time.perf_counter_ns() - start) / iters)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots-dir", default=str(Path(__file__).resolve().parents[2] / "robots"))
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    rounds, iters = (3, 5_000) if args.quick else (5, 50_000)
    rng = np.random.default_rng(1)
    raw, corrected = {}, {}
    overhead = None
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for name, frame, floating in CASES:
        urdf = str(Path(args.robots_dir) / name / f"{name}.urdf")
        model = (
            pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())
            if floating
            else pin.buildModelFromUrdf(urdf)
        )
        data = model.createData()
        fid = model.getFrameId(frame, pin.BODY)
        lo = np.maximum(model.lowerPositionLimit, -1.0)
        hi = np.minimum(model.upperPositionLimit, 1.0)
        configs = []
        for _ in range(CONFIGS):
            q = rng.uniform(lo, hi)
            if floating:
                q[3:7] /= np.linalg.norm(q[3:7])
            configs.append(q)

        def fk(q):
            pin.framesForwardKinematics(model, data, q)

        def fk_jac(q):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            pin.getFrameJacobian(model, data, fid, lwa)

        def com_jac(q):
            pin.jacobianCenterOfMass(model, data, q)

        def noop(q):
            pin.isNormalized(model, q)

        if overhead is None:
            overhead = best_ns(noop, configs, rounds, iters)
        r = {
            "fk": best_ns(fk, configs, rounds, iters),
            "fk_jac": best_ns(fk_jac, configs, rounds, iters),
            "com_jac": best_ns(com_jac, configs, rounds, iters),
        }
        raw[name] = {k: round(v, 1) for k, v in r.items()}
        corrected[name] = {k: round(max(v - CALLS[k] * overhead, 0.0), 1) for k, v in r.items()}
    out = {
        "version": pin.__version__,
        "overhead_ns": round(overhead, 1),
        "calls": "fk 1, fk_jac 3, com_jac 1",
        "raw": raw,
        **corrected,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
