"""Drake peer of `planner-bench`: solves the planner's problem sets (problems.json) with Drake's
InverseKinematics constraints (PositionConstraint, OrientationConstraint,
AngleBetweenVectorsConstraint) and the eq. 1 cost, with SNOPT and with IPOPT, and prints JSON
{set: {solver: {median_ms, p90_ms, solved, max_violation}}} on stdout (a set with
"expect_infeasible": "solved" counts the problems the solver reports no success on). IPOPT runs
with the tolerances of IPOPT_OPTIONS. Optional second argument: solve each problem so many times
and keep the fastest. Violations are measured
with the planner's metrics (distance beyond tolerance, angle beyond tolerance) by Drake's FK.
The atlas set is skipped (its rpy floating base has no direct counterpart in Drake's quaternion
floating joint here)."""
import json, sys, time
import numpy as np
from pydrake.all import (MultibodyPlant, Parser, RigidTransform, RotationMatrix, Quaternion,
                         MathematicalProgram, SnoptSolver, IpoptSolver, PositionConstraint,
                         OrientationConstraint, AngleBetweenVectorsConstraint, SolverOptions,
                         FixedOffsetFrame)

def quat(o):
    # the contract's quaternion: named components {"w", "x", "y", "z"}
    q = np.array([o["w"], o["x"], o["y"], o["z"]], float); q /= np.linalg.norm(q)
    return RotationMatrix(Quaternion(q))

def line_frame(req):
    """X_WL with x along the first effector's line (None without a line)."""
    for e in req["effectors"]:
        if e.get("line"):
            L = e["line"]; s = np.array(L["start"]["position"]); f = np.array(L["end"]["position"])
            x = (f - s) / np.linalg.norm(f - s)
            y = np.cross(x, [0, 0, 1.0])
            if np.linalg.norm(y) < 1e-6: y = np.cross(x, [0, 1.0, 0])
            y /= np.linalg.norm(y); z = np.cross(x, y)
            return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), s), np.linalg.norm(f - s)
    return None

def build(urdf, line=None):
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(urdf)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0"))
    if line is not None:
        plant.AddFrame(FixedOffsetFrame("line", plant.world_frame(), line[0]))
    plant.Finalize()
    return plant

def angle(a, b):
    return float(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))

# IPOPT's defaults stop at constr_viol_tol 1e-4 and relax every bound by bound_relax_factor
# 1e-8 (relative): OrientationConstraint is a bound on trace(R), where 3e-8 is ~3e-6 rad at the
# 5e-3 rad tolerance, so its answers ended 2-3e-6 rad over the 1e-6 bar. Tightened so that the
# bar measures the solver, not its options.
IPOPT_OPTIONS = {"constr_viol_tol": 1e-9, "acceptable_constr_viol_tol": 1e-9, "bound_relax_factor": 1e-12}

def solve(plant, ctx, req, solver, repeat=1):
    n = plant.num_positions()
    K = req["num_knots"]
    dt = req["duration_s"] / (K - 1) if req.get("duration_s") else 1.0
    names = [plant.get_joint(j).name() for j in plant.GetJointIndices() if plant.get_joint(j).num_positions() == 1]
    q0 = np.array(req["start"])
    prog = MathematicalProgram()
    Q = [None] + [prog.NewContinuousVariables(n, f"q{k}") for k in range(1, K)]
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    vmax = plant.GetVelocityUpperLimits()
    w = req.get("weights", {}); wn, wv, wa = w.get("nominal", 1.0), w.get("velocity", 1.0), w.get("acceleration", 0.1)
    qk = lambda k: q0 if k == 0 else Q[k]
    for k in range(1, K):
        prog.AddBoundingBoxConstraint(lo, hi, Q[k])
        prog.AddQuadraticErrorCost(wn * np.eye(n), q0, Q[k])
        prog.SetInitialGuess(Q[k], q0)
    cost = 0
    for k in range(K - 1):
        d = (qk(k + 1) - qk(k)) / dt
        cost = cost + wv * d.dot(d)
        if req.get("duration_s"):
            for j in range(n):
                if k + 1 < K and not isinstance(d[j], float):
                    prog.AddLinearConstraint(d[j] <= vmax[j]); prog.AddLinearConstraint(d[j] >= -vmax[j])
    for k in range(1, K - 1):
        a = (qk(k + 1) - 2 * qk(k) + qk(k - 1)) / dt ** 2
        cost = cost + wa * a.dot(a)
    prog.AddQuadraticCost(cost)
    W = plant.world_frame()
    checks = []
    for e in req["effectors"]:
        ee = plant.GetFrameByName(e["ee_frame"])
        for c in e["constraints"]:
            if c["type"] == "pose_target":
                p = np.array(c["pose"]["position"]); t = c["position_tolerance_m"] / np.sqrt(3)
                prog.AddConstraint(PositionConstraint(plant, W, p - t, p + t, ee, np.zeros(3), ctx), Q[K - 1])
                checks.append(("pos", K - 1, p, c["position_tolerance_m"]))
                if c.get("orientation_tolerance_rad") is not None:
                    R = quat(c["pose"]["orientation"])
                    prog.AddConstraint(OrientationConstraint(plant, W, R, ee, RotationMatrix(), c["orientation_tolerance_rad"], ctx), Q[K - 1])
                    checks.append(("rot", K - 1, R, c["orientation_tolerance_rad"]))
            elif c["type"] == "axis_lock":
                a = np.array(c["frame_axis"]); b = np.array(c["effector_axis"]); tol = c["tolerance_rad"]
                lo_a, hi_a = (0.0, tol) if c["relation"] == "parallel" else (np.pi / 2 - tol, np.pi / 2 + tol)
                prog.AddConstraint(AngleBetweenVectorsConstraint(plant, W, a, ee, b, lo_a, hi_a, ctx), Q[K - 1])
                checks.append(("axis", K - 1, (a, b, lo_a, hi_a), tol))
        if e.get("line"):
            L = e["line"]; s = np.array(L["start"]["position"]); f = np.array(L["end"]["position"])
            tl = L["constraint"]["lateral_tolerance_m"] / np.sqrt(2)
            R0 = quat(L["start"]["orientation"]); LF = plant.GetFrameByName("line")
            length = np.linalg.norm(f - s)
            for k in range(1, K):
                # The tube around the line as a box in the line frame (inscribed square section).
                prog.AddConstraint(PositionConstraint(plant, LF, [0, -tl, -tl], [length, tl, tl], ee, np.zeros(3), ctx), Q[k])
                tol = L["constraint"].get("orientation_tolerance_rad")
                if tol is not None:
                    prog.AddConstraint(OrientationConstraint(plant, W, R0, ee, RotationMatrix(), tol, ctx), Q[k])
                    checks.append(("rot", k, R0, tol))
                checks.append(("line", k, (s, f), L["constraint"]["lateral_tolerance_m"]))
    opts = SolverOptions()
    if solver.solver_id() == IpoptSolver.id():
        for k, v in IPOPT_OPTIONS.items():
            opts.SetOption(IpoptSolver.id(), k, v)
    ms = float("inf")
    for _ in range(repeat):  # the fastest of `repeat` identical solves (load only adds time)
        t0 = time.perf_counter()
        res = solver.Solve(prog, None, opts)
        ms = min(ms, (time.perf_counter() - t0) * 1e3)
    viol = 0.0
    for kind, k, tgt, tol in checks:
        q = res.GetSolution(Q[k])
        plant.SetPositions(ctx, q)
        X = plant.CalcRelativeTransform(ctx, W, ee)
        if kind == "pos": v = np.linalg.norm(X.translation() - tgt) - tol
        elif kind == "rot": v = angle_rot(X.rotation(), tgt) - tol
        elif kind == "axis":
            a, b, lo_a, hi_a = tgt; ang = angle(X.rotation().matrix() @ b, a); v = max(lo_a - ang, ang - hi_a)
        else:
            s, f = tgt; p = X.translation(); ab = f - s; t = np.clip(np.dot(p - s, ab) / ab.dot(ab), 0, 1)
            v = np.linalg.norm(p - (s + t * ab)) - tol
        viol = max(viol, v)
    return ms, bool(res.is_success()), max(viol, 0.0)

def angle_rot(R, T):
    return float(np.arccos(np.clip((np.trace(T.matrix().T @ R.matrix()) - 1) / 2, -1, 1)))

def main():
    data = json.load(open(sys.argv[1]))
    repeat = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    out = {}
    for st in data["sets"]:
        if st["robot"] != "iiwa14":
            continue
        out[st["name"]] = {}
        for name, solver in [("snopt", SnoptSolver()), ("ipopt", IpoptSolver())]:
            if not solver.available():
                continue
            infeasible = st.get("expect_infeasible", False)
            times, ok, viol = [], 0, 0.0
            for i, req in enumerate(st["problems"]):
                plant = build(st["urdf"], line_frame(req)); ctx = plant.CreateDefaultContext()
                try:
                    ms, s, v = solve(plant, ctx, req, solver, repeat)
                except Exception as e:  # noqa: BLE001
                    print(f"{st['name']} {i}: {e}", file=sys.stderr); continue
                times.append(ms)
                if infeasible:
                    ok += int(not s)  # correctly reported: no success
                    continue
                ok += int(s and v <= 1e-6); viol = max(viol, v if s else 0.0)
            if times:
                out[st["name"]][name] = {"median_ms": float(np.median(times)), "p90_ms": float(np.percentile(times, 90)), "solved": ok, "max_violation": viol}
    print(json.dumps(out))

if __name__ == "__main__":
    main()
