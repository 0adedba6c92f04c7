// A URDF as a three.js kinematic tree: each joint is a fixed origin frame holding a motion
// frame (rotation about or translation along the joint axis by q) holding the child link. Links
// are drawn from their visual primitives (box, cylinder, sphere, capsule), else from their
// collision primitives; a link with neither (meshes only, or nothing) is drawn as capsules from its
// origin to each child joint.
import * as THREE from "three";

const nums = (s, n, dflt) => {
  if (s == null) return dflt.slice();
  const v = s.trim().split(/\s+/).map(Number);
  return v.length === n && v.every(Number.isFinite) ? v : dflt.slice();
};

function origin(el) {
  const o = el && [...el.children].find((c) => c.tagName === "origin");
  return {
    xyz: nums(o?.getAttribute("xyz"), 3, [0, 0, 0]),
    rpy: nums(o?.getAttribute("rpy"), 3, [0, 0, 0]),
  };
}

export function parseUrdf(text) {
  const doc = new DOMParser().parseFromString(text, "application/xml");
  const err = doc.getElementsByTagName("parsererror")[0];
  if (err) throw new Error(`URDF does not parse: ${err.textContent}`);
  const top = [...doc.documentElement.children];
  const colors = new Map();
  for (const m of top.filter((c) => c.tagName === "material")) {
    const c = m.getElementsByTagName("color")[0];
    if (c) colors.set(m.getAttribute("name"), nums(c.getAttribute("rgba"), 4, [0.7, 0.7, 0.7, 1]));
  }
  const links = new Map();
  for (const l of top.filter((c) => c.tagName === "link")) {
    const shapes = (tag) => {
      const list = [];
      for (const v of [...l.children].filter((c) => c.tagName === tag)) {
        const g = [...v.children].find((c) => c.tagName === "geometry");
        const shape = g && [...g.children][0];
        if (!shape) continue;
        const mat = [...v.children].find((c) => c.tagName === "material");
        const c = mat && mat.getElementsByTagName("color")[0];
        const rgba = c ? nums(c.getAttribute("rgba"), 4, [0.7, 0.7, 0.7, 1]) : colors.get(mat?.getAttribute("name"));
        const geom = { type: shape.tagName };
        if (shape.tagName === "box") geom.size = nums(shape.getAttribute("size"), 3, [0.05, 0.05, 0.05]);
        if (shape.tagName === "cylinder" || shape.tagName === "capsule") {
          geom.radius = Number(shape.getAttribute("radius"));
          geom.length = Number(shape.getAttribute("length"));
        }
        if (shape.tagName === "sphere") geom.radius = Number(shape.getAttribute("radius"));
        list.push({ origin: origin(v), geom, rgba });
      }
      return list;
    };
    const visuals = shapes("visual");
    const collisions = shapes("collision");
    links.set(l.getAttribute("name"), { name: l.getAttribute("name"), visuals, collisions });
  }
  const joints = [];
  for (const j of top.filter((c) => c.tagName === "joint")) {
    const child = (t) => [...j.children].find((c) => c.tagName === t);
    joints.push({
      name: j.getAttribute("name"),
      type: j.getAttribute("type"),
      parent: child("parent")?.getAttribute("link"),
      child: child("child")?.getAttribute("link"),
      origin: origin(j),
      axis: nums(child("axis")?.getAttribute("xyz"), 3, [1, 0, 0]),
    });
  }
  return { name: doc.documentElement.getAttribute("name"), links, joints };
}

function setOrigin(obj, o) {
  obj.position.set(...o.xyz);
  // URDF rpy: fixed axes X, Y, Z = R = Rz(yaw) Ry(pitch) Rx(roll), three's "ZYX" order.
  obj.rotation.set(o.rpy[0], o.rpy[1], o.rpy[2], "ZYX");
}

function capsuleBetween(a, b, radius, material) {
  const d = new THREE.Vector3().subVectors(b, a);
  const len = d.length();
  const mesh = new THREE.Mesh(new THREE.CapsuleGeometry(radius, Math.max(len, 1e-4), 4, 10), material);
  mesh.position.copy(a).addScaledVector(d, 0.5);
  if (len > 1e-9) mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), d.normalize());
  return mesh;
}

// opts.ghost: one semi-transparent material; opts.floatingJoint: the model's floating base joint
// name (its coordinates are NAME_x ... NAME_yaw in plans).
export function buildRobot(urdf, opts = {}) {
  const ghostMat = new THREE.MeshStandardMaterial({ color: 0x5ee6ff, transparent: true, opacity: 0.33, depthWrite: false });
  const matFor = (rgba) =>
    opts.ghost
      ? ghostMat
      : new THREE.MeshStandardMaterial({ color: new THREE.Color(rgba?.[0] ?? 0.72, rgba?.[1] ?? 0.74, rgba?.[2] ?? 0.78), metalness: 0.1, roughness: 0.7 });
  const linkObj = new Map();
  for (const l of urdf.links.values()) {
    const g = new THREE.Group();
    g.name = l.name;
    linkObj.set(l.name, g);
  }
  const stats = { drawn: 0, capsules: 0 };
  const joints = new Map();
  const children = new Set();
  const childJoints = new Map();
  for (const j of urdf.joints) {
    const parent = linkObj.get(j.parent);
    const child = linkObj.get(j.child);
    if (!parent || !child) continue;
    const frame = new THREE.Group();
    setOrigin(frame, j.origin);
    const motion = new THREE.Group();
    frame.add(motion);
    motion.add(child);
    parent.add(frame);
    const axis = new THREE.Vector3(...j.axis);
    if (axis.lengthSq() > 0) axis.normalize();
    joints.set(j.name, { j, motion, axis });
    children.add(j.child);
    if (!childJoints.has(j.parent)) childJoints.set(j.parent, []);
    childJoints.get(j.parent).push(new THREE.Vector3(...j.origin.xyz));
  }
  for (const l of urdf.links.values()) {
    const g = linkObj.get(l.name);
    const draw = (list) => {
      let n = 0;
      for (const v of list) {
        let geo = null;
        const s = v.geom;
        if (s.type === "box") geo = new THREE.BoxGeometry(...s.size);
        else if (s.type === "sphere") geo = new THREE.SphereGeometry(s.radius, 20, 14);
        else if (s.type === "cylinder") geo = new THREE.CylinderGeometry(s.radius, s.radius, s.length, 24).rotateX(Math.PI / 2);
        else if (s.type === "capsule") geo = new THREE.CapsuleGeometry(s.radius, s.length, 4, 12).rotateX(Math.PI / 2);
        if (!geo) continue;
        const mesh = new THREE.Mesh(geo, matFor(v.rgba));
        setOrigin(mesh, v.origin);
        g.add(mesh);
        n++;
      }
      return n;
    };
    // visual primitives, else collision primitives, else capsules
    let drawn = draw(l.visuals);
    if (drawn === 0) drawn = draw(l.collisions);
    stats[drawn > 0 ? "drawn" : "capsules"]++;
    if (drawn === 0) {
      const zero = new THREE.Vector3();
      const ends = (childJoints.get(l.name) ?? []).filter((p) => p.length() > 1e-3);
      for (const p of ends) g.add(capsuleBetween(zero, p, 0.03, matFor(null)));
      if (ends.length === 0) g.add(new THREE.Mesh(new THREE.SphereGeometry(0.025, 12, 8), matFor(null)));
    }
  }
  const rootName = [...urdf.links.keys()].find((n) => !children.has(n));
  const base = new THREE.Group(); // floating base pose
  if (rootName) base.add(linkObj.get(rootName));
  const root = new THREE.Group();
  root.add(base);

  function setJoint(name, q) {
    const jt = joints.get(name);
    if (!jt || !Number.isFinite(q)) return false;
    const t = jt.j.type;
    if (t === "revolute" || t === "continuous") jt.motion.quaternion.setFromAxisAngle(jt.axis, q);
    else if (t === "prismatic") jt.motion.position.copy(jt.axis).multiplyScalar(q);
    else return false;
    return true;
  }
  const fb = opts.floatingJoint;
  const fbNames = fb ? ["x", "y", "z", "roll", "pitch", "yaw"].map((s) => `${fb}_${s}`) : [];

  return {
    root,
    stats,
    setState(names, q, pose) {
      names.forEach((n, i) => setJoint(n, q[i]));
      if (fb && pose) {
        const r = pose.rotation;
        base.position.set(pose.translation.x, pose.translation.y, pose.translation.z);
        if (Math.hypot(r.w, r.x, r.y, r.z) > 0.5) base.quaternion.set(r.x, r.y, r.z, r.w);
      }
    },
    // One plan sample: named coordinates, the floating base's among them.
    setPlanPoint(names, q) {
      const fbv = [0, 0, 0, 0, 0, 0];
      let fbSeen = false;
      names.forEach((n, i) => {
        const k = fbNames.indexOf(n);
        if (k >= 0) {
          fbv[k] = q[i];
          fbSeen = true;
        } else setJoint(n, q[i]);
      });
      if (fbSeen) {
        base.position.set(fbv[0], fbv[1], fbv[2]);
        base.rotation.set(fbv[3], fbv[4], fbv[5], "ZYX");
      }
    },
    // the floating base's world pose (identity for a fixed base): nudges are in the base frame
    baseQuaternion() {
      return base.quaternion.clone();
    },
    frameQuaternion(name) {
      const o = linkObj.get(name);
      if (!o) return null;
      root.updateMatrixWorld(true);
      return new THREE.Quaternion().setFromRotationMatrix(o.matrixWorld);
    },
    framePosition(name) {
      const o = linkObj.get(name);
      if (!o) return null;
      root.updateMatrixWorld(true);
      return new THREE.Vector3().setFromMatrixPosition(o.matrixWorld);
    },
  };
}
