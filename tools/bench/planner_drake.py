"""Drake peer of `planner-bench`: solves the planner's problem sets (problems.json) with Drake's
InverseKinematics constraints (PositionConstraint, OrientationConstraint,
AngleBetweenVectorsConstraint) and the eq. 1 cost, with SNOPT and with IPOPT, and prints JSON
{set: {solver: {median_ms, p90_ms, solved, max_violation}}} on stdout (a set with
"expect_infeasible": "solved" counts the problems the solver reports no success on). IPOPT runs
with the tolerances of IPOPT_OPTIONS. Optional second argument: solve each problem so many times
and keep the fastest. Violations are measured
with the planner's metrics (distance beyond tolerance, angle beyond tolerance) by Drake's FK.
The atlas set (a set with "balance") is solved on Drake's own model of the URDF: the pelvis a free
body (a quaternion and a position, Drake's floating joint; ours has x, y, z, roll, pitch, yaw),
the unit quaternion constrained, the hand's position box, each sole held by three points at their
start positions (its origin and 0.1 m along its x and y: the pose, without OrientationConstraint's
degenerate zero-angle bound), the centre of mass in the request's support polygon
(ComInPolyhedronConstraint with the halfplanes the bench exports), the same quadratic cost on
Drake's coordinates (the base rotation's weight on quaternion components, about a quarter of ours
on angles).

A set with "collision_geometry" (the obstacle set) is solved on a plant whose URDF collision and
visual elements are replaced by the planner's own primitives (the same shapes, so both sides
check the same geometry), with the request's world objects as anchored geometry, every pair the
planner does not check filtered out, and Drake's MinimumDistanceLowerBoundConstraint (bound: the
request's margin; Drake's default influence offset and penalty) at every knot but the fixed first
and at SUBDIVISIONS configurations between each two knots (auxiliary variables on the segment:
Drake's constraint is per configuration, ours checks whole segments). The bench measures both
sides' motions with one dense check of its own, from the knots each returns ("solutions")."""
import json, sys, time
import numpy as np
from pydrake.all import (MultibodyPlant, Parser, RigidTransform, RotationMatrix, Quaternion,
                         MathematicalProgram, SnoptSolver, IpoptSolver, PositionConstraint,
                         OrientationConstraint, AngleBetweenVectorsConstraint, SolverOptions,
                         FixedOffsetFrame, DiagramBuilder, AddMultibodyPlantSceneGraph,
                         MinimumDistanceLowerBoundConstraint, CollisionFilterDeclaration,
                         GeometrySet, Box, Cylinder, Capsule, Sphere, CoulombFriction,
                         RollPitchYaw)
import xml.etree.ElementTree as ET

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

def pose(p):
    return RigidTransform(quat(p["orientation"]), np.array(p["position"], float))

def drake_shape(s):
    k = s["kind"]
    if k == "box": return Box(*s["size"])
    if k == "cylinder": return Cylinder(s["radius"], s["length"])
    if k == "capsule": return Capsule(s["radius"], s["length"])
    return Sphere(s["radius"])

def bare_urdf(urdf):
    """The URDF's text without visual and collision elements (the bench registers its own shapes,
    or none) and without safety_controller tags (Drake warns on each; not a kinematic field)."""
    root = ET.parse(urdf).getroot()
    for element in list(root.iter("link")) + list(root.iter("joint")):
        for child in list(element):
            if child.tag in ("visual", "collision", "safety_controller"):
                element.remove(child)
    return ET.tostring(root, encoding="unicode")

def build_with_geometry(urdf, geometry, req):
    """(diagram, plant) with the planner's primitives on the links, the request's world objects
    anchored, and only the planner's checked pairs (and link / object pairs) left unfiltered."""
    b = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(b, 0.0)
    Parser(plant).AddModelsFromString(bare_urdf(urdf), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0"))
    ids = {}
    for i, s in enumerate(geometry["shapes"]):
        body = plant.GetBodyByName(s["link"])
        gid = plant.RegisterCollisionGeometry(body, pose(s["origin"]), drake_shape(s["shape"]), f"{s['link']}#{i}", CoulombFriction(0.5, 0.5))
        ids.setdefault(s["link"], []).append(gid)
    coll = req["collision"]
    for o in coll["objects"]:
        if o.get("attached_to"):
            raise ValueError("held objects are not in the obstacle set")
        plant.RegisterCollisionGeometry(plant.world_body(), pose(o["pose"]), drake_shape(o["shape"]), o["name"], CoulombFriction(0.5, 0.5))
    plant.Finalize()
    diagram = b.Build()
    # Every link pair the planner does not check is filtered (Drake filters only parent / child).
    checked = {tuple(sorted(p)) for p in geometry["checked_pairs"]} if coll.get("self_collision", True) else set()
    links = sorted(ids)
    decl = CollisionFilterDeclaration()
    for i, a in enumerate(links):
        for bl in links[i + 1:]:
            if (a, bl) not in checked:
                decl.ExcludeBetween(GeometrySet(ids[a]), GeometrySet(ids[bl]))
    sg.collision_filter_manager().Apply(decl)
    return diagram, plant

def min_distance(plant, ctx, q):
    plant.SetPositions(ctx, q)
    query = plant.get_geometry_query_input_port().Eval(ctx)
    pairs = query.ComputeSignedDistancePairwiseClosestPoints(1.0)
    return min((p.distance for p in pairs), default=float("inf"))

def angle(a, b):
    return float(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))

# IPOPT's defaults stop at constr_viol_tol 1e-4 and relax every bound by bound_relax_factor
# 1e-8 (relative): OrientationConstraint is a bound on trace(R), where 3e-8 is ~3e-6 rad at the
# 5e-3 rad tolerance, so its answers ended 2-3e-6 rad over the 1e-6 bar. Tightened so that the
# bar measures the solver, not its options.
# Configurations checked between two knots of a collision problem (Drake's constraint is per
# configuration; ours checks the segment by conservative advancement).
SUBDIVISIONS = 3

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
    if req.get("collision"):
        margin = req["collision"].get("margin_m", 0.01)
        for k in range(1, K):
            prog.AddConstraint(MinimumDistanceLowerBoundConstraint(plant, margin, ctx), Q[k])
            checks.append(("dist", k, None, margin))
            # Between knots: SUBDIVISIONS configurations on the joint-space segment, each an
            # auxiliary variable tied to its two knots by a linear equality, the same constraint.
            for j in range(1, SUBDIVISIONS + 1):
                s = j / (SUBDIVISIONS + 1)
                A = prog.NewContinuousVariables(n, f"s{k}_{j}")
                prog.AddLinearEqualityConstraint(A - (1 - s) * qk(k - 1) - s * Q[k], np.zeros(n))
                prog.SetInitialGuess(A, q0)
                prog.AddConstraint(MinimumDistanceLowerBoundConstraint(plant, margin, ctx), A)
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
        if kind == "dist":
            viol = max(viol, tol - min_distance(plant, ctx, q))
            continue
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
    knots = [q0.tolist()] + [res.GetSolution(Q[k]).tolist() for k in range(1, K)]
    return ms, bool(res.is_success()), max(viol, 0.0), knots

def solve_atlas(urdf, balance, req, solver, repeat=1):
    """One atlas CoM IK problem (2 knots): (ms, success, violation)."""
    from pydrake.all import ComInPolyhedronConstraint, AddUnitQuaternionConstraintOnPlant
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(bare_urdf(urdf), "urdf")
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    n = plant.num_positions()
    # Ours (dof_names order) to Drake's positions: the floating base's six, then every joint.
    names = balance["dof_names"]
    fb = {k: names.index(f"floating_base_{k}") for k in ("x", "y", "z", "roll", "pitch", "yaw")}
    base = [b for b in (plant.get_body(i) for i in plant.GetFloatingBaseBodies())][0]
    def to_drake(q):
        x = np.zeros(n)
        plant.SetPositions(ctx, x)
        R = RotationMatrix(RollPitchYaw(q[fb["roll"]], q[fb["pitch"]], q[fb["yaw"]]))
        plant.SetFreeBodyPose(ctx, base, RigidTransform(R, [q[fb["x"]], q[fb["y"]], q[fb["z"]]]))
        for i, nm in enumerate(names):
            if not nm.startswith("floating_base_"):
                plant.GetJointByName(nm).set_angle(ctx, q[i])
        return plant.GetPositions(ctx).copy()
    q0 = to_drake(np.array(req["start"])); qn = to_drake(np.array(req.get("nominal") or req["start"]))
    prog = MathematicalProgram()
    Q = prog.NewContinuousVariables(n, "q")
    AddUnitQuaternionConstraintOnPlant(plant, Q, prog)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    prog.AddBoundingBoxConstraint(lo, hi, Q)
    w = req.get("weights", {}); wn, wv = w.get("nominal", 1.0), w.get("velocity", 1.0)
    prog.AddQuadraticErrorCost(wn * np.eye(n), qn, Q)
    prog.AddQuadraticErrorCost(wv * np.eye(n), q0, Q)
    prog.SetInitialGuess(Q, q0)
    W = plant.world_frame()
    plant.SetPositions(ctx, q0)
    checks = []
    for sole in balance["soles"]:
        F = plant.GetFrameByName(sole)
        for pt in ([0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]):
            p = plant.CalcPointsPositions(ctx, F, np.array(pt, float), W)[:, 0]
            prog.AddConstraint(PositionConstraint(plant, W, p, p, F, np.array(pt, float), ctx), Q)
            checks.append(("point", F, np.array(pt, float), p))
    H = np.array(balance["halfplanes"])
    A = np.column_stack([H[:, 0], H[:, 1], np.zeros(len(H))])
    prog.AddConstraint(ComInPolyhedronConstraint(plant, None, W, A, np.full(len(H), -np.inf), H[:, 2], ctx), Q)
    for e in req["effectors"]:
        ee = plant.GetFrameByName(e["ee_frame"])
        for c in e["constraints"]:
            p = np.array(c["pose"]["position"]); t = c["position_tolerance_m"] / np.sqrt(3)
            prog.AddConstraint(PositionConstraint(plant, W, p - t, p + t, ee, np.zeros(3), ctx), Q)
            checks.append(("pos", ee, p, c["position_tolerance_m"]))
    opts = SolverOptions()
    if solver.solver_id() == IpoptSolver.id():
        for k, v in IPOPT_OPTIONS.items():
            opts.SetOption(IpoptSolver.id(), k, v)
    ms = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = solver.Solve(prog, None, opts)
        ms = min(ms, (time.perf_counter() - t0) * 1e3)
    q = res.GetSolution(Q)
    plant.SetPositions(ctx, q)
    viol = 0.0
    for kind, F, a, b in checks:
        if kind == "point":
            viol = max(viol, np.linalg.norm(plant.CalcPointsPositions(ctx, F, a, W)[:, 0] - b))
        else:
            viol = max(viol, np.linalg.norm(plant.CalcRelativeTransform(ctx, W, F).translation() - a) - b)
    com = plant.CalcCenterOfMassPositionInWorld(ctx)
    viol = max(viol, float(np.max(H[:, 0] * com[0] + H[:, 1] * com[1] - H[:, 2])))
    viol = max(viol, abs(np.linalg.norm(q[base.floating_positions_start():base.floating_positions_start() + 4]) - 1))
    return ms, bool(res.is_success()), max(viol, 0.0)

def angle_rot(R, T):
    return float(np.arccos(np.clip((np.trace(T.matrix().T @ R.matrix()) - 1) / 2, -1, 1)))

def main():
    data = json.load(open(sys.argv[1]))
    repeat = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    out = {}
    for st in data["sets"]:
        if st["robot"] != "iiwa14" and "balance" not in st:
            continue
        out[st["name"]] = {}
        for name, solver in [("snopt", SnoptSolver()), ("ipopt", IpoptSolver())]:
            if not solver.available():
                continue
            infeasible = st.get("expect_infeasible", False)
            times, ok, viol, sols = [], 0, 0.0, []
            geometry = st.get("collision_geometry")
            for i, req in enumerate(st["problems"]):
                if "balance" in st:
                    try:
                        # IPOPT takes 5-20 s per atlas problem here: solved once.
                        ms, s, v = solve_atlas(st["urdf"], st["balance"], req, solver, 1 if name == "ipopt" else repeat)
                    except Exception as e:  # noqa: BLE001
                        print(f"{st['name']} {i}: {e}", file=sys.stderr); continue
                    times.append(ms); ok += int(s and v <= 1e-6); viol = max(viol, v if s else 0.0)
                    continue
                if geometry is not None:
                    diagram, plant = build_with_geometry(st["urdf"], geometry, req)
                    dctx = diagram.CreateDefaultContext()
                    ctx = plant.GetMyMutableContextFromRoot(dctx)
                else:
                    plant = build(st["urdf"], line_frame(req)); ctx = plant.CreateDefaultContext()
                try:
                    # IPOPT takes 5-60 s per collision problem: solved once there.
                    slow = geometry is not None and name == "ipopt"
                    ms, s, v, knots = solve(plant, ctx, req, solver, 1 if slow else repeat)
                except Exception as e:  # noqa: BLE001
                    print(f"{st['name']} {i}: {e}", file=sys.stderr); sols.append(None); continue
                times.append(ms)
                sols.append({"q": knots, "success": s} if geometry is not None else None)
                if infeasible:
                    ok += int(not s)  # correctly reported: no success
                    continue
                ok += int(s and v <= 1e-6); viol = max(viol, v if s else 0.0)
            if times:
                out[st["name"]][name] = {"median_ms": float(np.median(times)), "p90_ms": float(np.percentile(times, 90)), "solved": ok, "max_violation": viol}
                if geometry is not None:
                    out[st["name"]][name]["solutions"] = sols
    print(json.dumps(out))

if __name__ == "__main__":
    main()
