// What a KB entry or a task model learned, drawn on the object it applies to: every TSR as a box
// of the hand positions it allows (in the TSR frame, object * origin), every axis lock as a cone
// of the directions the hand axis may take (parallel) or a ring about the object axis it must
// stay perpendicular to, every pose target as a sphere of its tolerance. Objects free about a
// symmetry axis are drawn at angle 0 of that axis.
import * as THREE from "three";

const COLORS = [0x3fb7ff, 0xffb000, 0x7dff6a, 0xff4fd8, 0xc89bff, 0xff7b72];

export function poseMatrix(p) {
  const o = p.orientation;
  const m = new THREE.Matrix4();
  m.compose(new THREE.Vector3(...p.position), new THREE.Quaternion(o.x, o.y, o.z, o.w), new THREE.Vector3(1, 1, 1));
  return m;
}

// `items`: [{ label, constraints, mean? (a pose in the goal frame), color index }] in the frame
// `frame` (a world Matrix4). Returns what was drawn, in world coordinates.
export function drawConstraints(group, frame, items) {
  const drawn = { boxes: [], cones: [], rings: [], spheres: [] };
  const rot = new THREE.Quaternion();
  frame.decompose(new THREE.Vector3(), rot, new THREE.Vector3());
  for (const it of items) {
    const color = COLORS[it.color % COLORS.length];
    // where the hand's axes start from: the learned mean, else the TSR's origin, else the target
    let apex = it.mean ? new THREE.Vector3(...it.mean.position).applyMatrix4(frame) : null;
    for (const c of it.constraints) {
      if (c.type === "tsr") {
        const f = frame.clone().multiply(poseMatrix(c.origin));
        const b = c.position_bounds_m;
        const size = b.map(([lo, hi]) => Math.max(hi - lo, 0.002));
        const mid = new THREE.Vector3(...b.map(([lo, hi]) => (lo + hi) / 2));
        const box = new THREE.Mesh(
          new THREE.BoxGeometry(...size),
          new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.22, depthWrite: false }),
        );
        box.add(new THREE.LineSegments(new THREE.EdgesGeometry(box.geometry), new THREE.LineBasicMaterial({ color })));
        const m = f.clone().multiply(new THREE.Matrix4().makeTranslation(mid.x, mid.y, mid.z));
        box.applyMatrix4(m);
        box.userData = { learned: "tsr", label: it.label };
        group.add(box);
        const center = new THREE.Vector3().setFromMatrixPosition(m);
        if (!apex) apex = center.clone();
        drawn.boxes.push({ label: it.label, center: center.toArray(), size, color });
      } else if (c.type === "pose_target") {
        const w = frame.clone().multiply(poseMatrix(c.pose));
        const center = new THREE.Vector3().setFromMatrixPosition(w);
        const s = new THREE.Mesh(
          new THREE.SphereGeometry(Math.max(c.position_tolerance_m, 0.004), 16, 12),
          new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.35, depthWrite: false }),
        );
        s.position.copy(center);
        s.userData = { learned: "pose_target", label: it.label };
        group.add(s);
        if (!apex) apex = center.clone();
        drawn.spheres.push({ label: it.label, center: center.toArray(), radius: c.position_tolerance_m });
      }
    }
    for (const c of it.constraints) {
      if (c.type !== "axis_lock" || !apex) continue;
      const axis = new THREE.Vector3(...c.frame_axis).normalize().applyQuaternion(rot);
      const h = 0.08;
      if (c.relation === "parallel") {
        // the hand axis may point anywhere in the cone about the object axis
        const r = h * Math.tan(Math.min(c.tolerance_rad, 1.4));
        const cone = new THREE.Mesh(
          new THREE.ConeGeometry(r, h, 24, 1, true),
          new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.3, side: THREE.DoubleSide, depthWrite: false }),
        );
        // ConeGeometry points along +y with its apex at +h/2: turn +y to -axis, so the apex is at
        // `apex` and the cone opens along the axis
        cone.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), axis.clone().negate());
        cone.position.copy(apex).addScaledVector(axis, h / 2);
        cone.userData = { learned: "axis_lock", label: it.label };
        group.add(cone);
        drawn.cones.push({ label: it.label, apex: apex.toArray(), axis: axis.toArray(), half_angle: c.tolerance_rad, effector_axis: c.effector_axis });
      } else {
        const ring = new THREE.Mesh(
          new THREE.TorusGeometry(h / 2, 0.002 + (h / 2) * Math.sin(Math.min(c.tolerance_rad, 1.4)) * 0.2, 6, 32),
          new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.5, depthWrite: false }),
        );
        ring.quaternion.setFromUnitVectors(new THREE.Vector3(0, 0, 1), axis);
        ring.position.copy(apex);
        ring.userData = { learned: "axis_lock", label: it.label };
        group.add(ring);
        drawn.rings.push({ label: it.label, center: apex.toArray(), normal: axis.toArray(), tolerance: c.tolerance_rad });
      }
    }
  }
  return drawn;
}

// The items of a KB entry (KbEntry JSON): one per learned keyframe and effector.
export function entryItems(entry) {
  const items = [];
  entry.keyframes.forEach((k, i) => {
    for (const e of k.effectors) {
      items.push({ label: `${entry.object_type}/${entry.mode} kf${i} ${e.role} ${e.gripper}`, constraints: e.constraints, mean: e.stats.mean, color: i });
    }
  });
  return items;
}

// The items of a C-LEARN task model's steps whose goal frame is `objectName`.
export function taskItems(model, objectName) {
  const items = [];
  model.steps.forEach((st, i) => {
    for (const e of st.effectors) {
      if (e.hold || e.goal.frame.kind !== "object" || e.goal.frame.name !== objectName) continue;
      items.push({ label: `${model.name} step ${i + 1} ${e.role} ${e.gripper}`, constraints: e.constraints, mean: e.nominal, color: i });
    }
  });
  return items;
}
