//! The contact model's and the push's hook into [`Sim::step`]: per end effector, the contacts
//! of its tool point and held object at a trial deflection, the deflection solved by
//! [`crate::contact::solve_deflection`], the arm moved by it, the wrench kept for the robot
//! state. The model itself is documented in [`crate::contact`].

use super::{pose_to_iso, robot_err, Sim};
use crate::contact::{
    solve_deflection, ContactConfig, ContactKind, ContactPoint, Deflection, Push,
};
use crate::error::SimError;
use apprentice_lcmtypes::bot_core::force_torque_t;
use apprentice_robot::nalgebra::{DMatrix, DVector};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use std::collections::HashMap;

/// Damping of the least squares that moves the joints by a deflection, metres.
const DEFLECT_DLS_DAMPING: f64 = 1e-3;
/// Newton steps putting the tool at its deflected point.
const DEFLECT_ITERATIONS: usize = 4;
/// Table key of the tool point among the contact keys.
const TABLE: usize = usize::MAX;

/// Per end effector state of the compliance model.
#[derive(Debug, Clone, Default)]
struct EffectorCompliance {
    /// Deflection at the last step, base frame.
    x: Vector3<f64>,
    /// Depth of each contact pushing at the last step.
    depths: HashMap<(ContactKind, (usize, usize)), f64>,
    force: Vector3<f64>,
    torque: Vector3<f64>,
    contacts: usize,
}

/// The arm impedance with contacts (when on) and pushes.
#[derive(Debug, Clone)]
pub(super) struct Compliance {
    cfg: ContactConfig,
    contacts_on: bool,
    /// (end effector index, push).
    pushes: Vec<(usize, Push)>,
    state: Vec<EffectorCompliance>,
}

impl Compliance {
    fn new(n: usize) -> Compliance {
        Compliance {
            cfg: ContactConfig::default(),
            contacts_on: false,
            pushes: Vec::new(),
            state: vec![EffectorCompliance::default(); n],
        }
    }

    pub(super) fn reset(&mut self) {
        for s in &mut self.state {
            *s = EffectorCompliance::default();
        }
    }
}

/// Which `force_torque_t` hand an end effector reports in: `Some(true)` left, `Some(false)`
/// right (see [`crate::contact`]).
fn hand_side(name: &str, only_one: bool) -> Option<bool> {
    let n = name.to_ascii_lowercase();
    if n.starts_with("left") || n.starts_with("l_") {
        Some(true)
    } else if n.starts_with("right") || n.starts_with("r_") || only_one {
        Some(false)
    } else {
        None
    }
}

/// The wrench of one end effector: force on the tool (base frame, N) and torque about the tool
/// point (base frame, N m), with the number of contacts pushing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    pub force: Vector3<f64>,
    pub torque: Vector3<f64>,
    pub contacts: usize,
    /// The tool point's deflection from where its setpoint puts it, base frame, metres.
    pub deflection: Vector3<f64>,
}

impl Sim {
    fn compliance_mut(&mut self) -> &mut Compliance {
        let n = self.effectors.len();
        self.compliance.get_or_insert_with(|| Compliance::new(n))
    }

    /// Turn the contact model on with `cfg` (validated; see [`crate::contact`]). It acts from the
    /// next step.
    pub fn set_contact(&mut self, cfg: ContactConfig) -> Result<(), SimError> {
        cfg.validate()?;
        let c = self.compliance_mut();
        c.cfg = cfg;
        c.contacts_on = true;
        Ok(())
    }

    /// Whether the contact model is on.
    pub fn contact(&self) -> Option<&ContactConfig> {
        self.compliance
            .as_ref()
            .filter(|c| c.contacts_on)
            .map(|c| &c.cfg)
    }

    /// Add a scripted push (its time counts from the last reset). Without the contact model
    /// the arm yields through the default arm impedance ([`ContactConfig::default`]'s `arm`, or
    /// the one [`Sim::set_contact`] set).
    pub fn add_push(&mut self, push: Push) -> Result<(), SimError> {
        let Some(e) = self.effectors.iter().position(|e| e.name == push.effector) else {
            return Err(SimError::PushEffector {
                effector: push.effector.clone(),
                known: self.effectors.iter().map(|e| e.name.clone()).collect(),
            });
        };
        self.compliance_mut().pushes.push((e, push));
        Ok(())
    }

    /// Remove every scripted push (a scripted hand that changes its force every step adds a
    /// one-step push after this).
    pub fn clear_pushes(&mut self) {
        if let Some(c) = &mut self.compliance {
            c.pushes.clear();
        }
    }

    /// The wrench on an end effector's tool at the last step (zero while the contact model and
    /// pushes are off).
    pub fn wrench(&self, effector: &str) -> Option<Wrench> {
        let e = self.effectors.iter().position(|x| x.name == effector)?;
        Some(match &self.compliance {
            Some(c) => Wrench {
                force: c.state[e].force,
                torque: c.state[e].torque,
                contacts: c.state[e].contacts,
                deflection: c.state[e].x,
            },
            None => Wrench {
                force: Vector3::zeros(),
                torque: Vector3::zeros(),
                contacts: 0,
                deflection: Vector3::zeros(),
            },
        })
    }

    /// The hands' wrenches as bot_core reports them (see [`crate::contact`] for the mapping).
    pub(super) fn force_torque(&self) -> force_torque_t {
        let mut ft = force_torque_t::default();
        let Some(c) = &self.compliance else {
            return ft;
        };
        let only_one = self.effectors.len() == 1;
        for (e, eff) in self.effectors.iter().enumerate() {
            let f = c.state[e].force.map(|v| v as f32);
            let t = c.state[e].torque.map(|v| v as f32);
            match hand_side(&eff.name, only_one) {
                Some(true) => {
                    ft.l_hand_force = vec![f.x, f.y, f.z];
                    ft.l_hand_torque = vec![t.x, t.y, t.z];
                }
                Some(false) => {
                    ft.r_hand_force = vec![f.x, f.y, f.z];
                    ft.r_hand_torque = vec![t.x, t.y, t.z];
                }
                None => {}
            }
        }
        ft
    }

    /// The free object that end effector `e` alone holds, with `hand_from_object`.
    fn held_alone(&self, e: usize) -> Option<(usize, Isometry3<f64>)> {
        self.objects.iter().enumerate().find_map(|(i, o)| {
            let c = &self.scene.objects[i];
            (o.holders.len() == 1 && o.holders[0].effector == e && !c.fixed && c.hinge.is_none())
                .then(|| (i, o.holders[0].hand_from_object))
        })
    }

    /// Contacts of end effector `e` with its tool deflected by `x` from `tcp0`.
    fn contacts_at(
        &self,
        cfg: &ContactConfig,
        e: usize,
        tcp0: &Isometry3<f64>,
        held: Option<(usize, Isometry3<f64>)>,
        x: &Vector3<f64>,
    ) -> Vec<ContactPoint> {
        let mut out = Vec::new();
        let tool = tcp0.translation.vector + x;
        let tcp = Translation3::from(*x) * tcp0;
        let band = cfg.max_depth_m;
        // The held object's pose and box corners.
        let held_pose = held.map(|(i, hfo)| (i, tcp * hfo));
        let corners: Vec<Vector3<f64>> = held_pose
            .map(|(i, pose)| {
                let b = &self.objects[i].body;
                (0..8)
                    .map(|k| {
                        let s = |bit: usize| if k & bit == 0 { -0.5 } else { 0.5 };
                        let c = Point3::new(s(1) * b.size[0], s(2) * b.size[1], s(4) * b.size[2]);
                        (pose * (b.object_from_visual * c)).coords
                    })
                    .collect()
            })
            .unwrap_or_default();
        // Table.
        if let Some(tz) = self.scene.table_z {
            let t = &cfg.table;
            for (k, p) in std::iter::once(&tool).chain(&corners).enumerate() {
                let d = tz - p.z;
                if d > 0.0
                    && d <= band
                    && (t.x[0]..=t.x[1]).contains(&p.x)
                    && (t.y[0]..=t.y[1]).contains(&p.y)
                {
                    out.push(ContactPoint {
                        kind: ContactKind::Table,
                        key: (TABLE, k),
                        point: *p,
                        depth: d,
                        normal: Vector3::z(),
                    });
                }
            }
        }
        for (j, (c, o)) in self.scene.objects.iter().zip(&self.objects).enumerate() {
            if held_pose.is_some_and(|(i, _)| i == j) {
                continue;
            }
            // Doors: the box of a hinged object this hand does not hold.
            if c.hinge.is_some() {
                if o.holders.iter().any(|h| h.effector == e) {
                    continue;
                }
                let frame = o.pose * o.body.object_from_visual;
                let inv = frame.inverse();
                let half = Vector3::from(o.body.size) / 2.0;
                for (k, p) in std::iter::once(&tool).chain(&corners).enumerate() {
                    let l = inv * Point3::from(*p);
                    if (0..3).all(|a| l[a].abs() < half[a]) {
                        let mut best = (f64::INFINITY, Vector3::zeros());
                        for a in 0..3 {
                            for sign in [-1.0, 1.0] {
                                let d = half[a] - sign * l[a];
                                if d < best.0 {
                                    let mut n = Vector3::zeros();
                                    n[a] = sign;
                                    best = (d, n);
                                }
                            }
                        }
                        out.push(ContactPoint {
                            kind: ContactKind::Door,
                            key: (j, k),
                            point: *p,
                            depth: best.0,
                            normal: frame.rotation * best.1,
                        });
                    }
                }
                continue;
            }
            // Holes: a bore or a container.
            let (radius, top, bottom, floor, ch) = if let Some(b) = c.bore {
                let vz = o.body.object_from_visual.translation.vector.z;
                (
                    b.radius,
                    b.top_z,
                    vz - o.body.size[2] / 2.0,
                    None,
                    b.chamfer_m,
                )
            } else if let Some(k) = c.container {
                (
                    k.inner_radius,
                    k.rim_z,
                    k.floor_z,
                    Some(k.floor_z),
                    k.chamfer_m,
                )
            } else {
                continue;
            };
            // The straight wall ends where the chamfer (45°, `ch` wide) begins.
            let wall_top = top - ch;
            let hole = o.pose;
            let inv = hole.inverse();
            let v = o.body.object_from_visual.translation.vector;
            let (hx, hy) = (o.body.size[0] / 2.0, o.body.size[1] / 2.0);
            let in_footprint = |l: &Vector3<f64>, r: f64| {
                (l.x - v.x).abs() <= hx + r && (l.y - v.y).abs() <= hy + r
            };
            let mut push = |kind, k, pl: Vector3<f64>, depth, nl: Vector3<f64>| {
                out.push(ContactPoint {
                    kind,
                    key: (j, k),
                    point: (hole * Point3::from(pl)).coords,
                    depth,
                    normal: hole.rotation * nl,
                })
            };
            let radial = |l: &Vector3<f64>| Vector3::new(l.x, l.y, 0.0);
            // The tool point on the face around the hole.
            let lt = (inv * Point3::from(tool)).coords;
            let de = top - lt.z;
            if radial(&lt).norm() > radius + ch && in_footprint(&lt, 0.0) && de > 0.0 && de <= band
            {
                push(ContactKind::HoleEdge, 4, lt, de, Vector3::z());
            }
            let Some((i, pose)) = held_pose else { continue };
            let body = &self.objects[i].body;
            let rc = body.radius;
            let centre = pose * Point3::from(body.object_from_visual.translation.vector);
            let axis = pose.rotation * Vector3::z() * (body.size[2] / 2.0);
            let a0 = (inv * (centre - axis)).coords;
            let a1 = (inv * (centre + axis)).coords;
            let (lo, hi) = if a0.z <= a1.z { (a0, a1) } else { (a1, a0) };
            // Walls: the axis segment clipped to the hole's height.
            let mut walls = Vec::new();
            if hi.z >= bottom && lo.z <= wall_top {
                let at = |z: f64| {
                    if (hi.z - lo.z).abs() < 1e-12 {
                        lo
                    } else {
                        lo + (hi - lo) * ((z - lo.z) / (hi.z - lo.z))
                    }
                };
                let ends = [
                    if lo.z < bottom { at(bottom) } else { lo },
                    if hi.z > wall_top { at(wall_top) } else { hi },
                ];
                for (k, p) in ends.iter().enumerate() {
                    let r = radial(p).norm();
                    let d = r + rc - radius;
                    if r > 1e-12 && r < radius + rc && d > 0.0 {
                        let u = radial(p) / r;
                        walls.push((k, p + u * rc, d, -u));
                    }
                }
            }
            // Edge: the lower end's disk on the face around the hole.
            let rb = radial(&lo).norm();
            let de = top - lo.z;
            let edge = (rb + rc > radius + ch && in_footprint(&lo, rc) && de > 0.0 && de <= band)
                .then_some(de);
            // Chamfer: the lower end's rim (its point farthest from the hole axis, at rb + rc)
            // inside the cone whose radius grows from `radius` at `wall_top` to `radius + ch` at
            // `top`: horizontal overlap h, depth h / √2 along the cone's normal (up and towards
            // the axis). With clearance (rc < radius) an overlap needs rb > 0.
            let chamfer = (ch > 0.0 && rb > 1e-12 && lo.z > wall_top && lo.z <= top)
                .then(|| {
                    let h = rb + rc - (radius + lo.z - wall_top);
                    let u = radial(&lo) / rb;
                    (h > 0.0).then(|| {
                        (
                            lo + u * rc,
                            h / std::f64::consts::SQRT_2,
                            (Vector3::z() - u) / std::f64::consts::SQRT_2,
                        )
                    })
                })
                .flatten();
            let lower_wall = walls.iter().find(|w| w.0 == 0).map(|w| w.2);
            match edge {
                Some(de) if lower_wall.is_none_or(|dw| de < dw) => {
                    let out_dir = if rb > 1e-12 {
                        radial(&lo) / rb
                    } else {
                        Vector3::zeros()
                    };
                    push(
                        ContactKind::HoleEdge,
                        2,
                        lo + out_dir * rc,
                        de,
                        Vector3::z(),
                    );
                }
                _ => {
                    for (k, p, d, n) in walls {
                        push(ContactKind::BoreWall, k, p, d, n);
                    }
                    if let Some((p, d, n)) = chamfer {
                        push(ContactKind::HoleEdge, 5, p, d, n);
                    }
                }
            }
            // A container's floor.
            if let Some(f) = floor {
                let d = f - lo.z;
                if rb < radius && d > 0.0 && d <= band {
                    push(ContactKind::HoleEdge, 3, lo, d, Vector3::z());
                }
            }
        }
        out
    }

    /// Solve every end effector's deflection for this step and move the arm by it. `t_s`: sim
    /// seconds since the last reset at the end of this step.
    pub(super) fn apply_compliance(&mut self, dt: f64, t_s: f64) -> Result<(), SimError> {
        let Some(mut comp) = self.compliance.take() else {
            return Ok(());
        };
        let result = self.apply_with(&mut comp, dt, t_s);
        self.compliance = Some(comp);
        result
    }

    fn apply_with(&mut self, comp: &mut Compliance, dt: f64, t_s: f64) -> Result<(), SimError> {
        let before = self.q.clone();
        let mut moved = false;
        for e in 0..self.effectors.len() {
            let push: Vector3<f64> = comp
                .pushes
                .iter()
                .filter(|(k, p)| *k == e && p.active_at(t_s))
                .map(|(_, p)| p.force)
                .sum();
            let tcp0 = self.effectors[e].tcp;
            let held = if comp.contacts_on {
                self.held_alone(e)
            } else {
                None
            };
            let st = &comp.state[e];
            let sol: Deflection = if comp.contacts_on {
                solve_deflection(
                    &comp.cfg,
                    push,
                    st.x,
                    dt,
                    &mut |x| self.contacts_at(&comp.cfg, e, &tcp0, held, x),
                    &|c| st.depths.get(&(c.kind, c.key)).copied(),
                )
            } else {
                solve_deflection(&comp.cfg, push, st.x, dt, &mut |_| Vec::new(), &|_| None)
            };
            let tool = tcp0.translation.vector + sol.x;
            let torque = sol
                .active
                .iter()
                .map(|a| (a.contact.point - tool).cross(&(a.contact.normal * a.force_n)))
                .sum();
            let s = &mut comp.state[e];
            s.depths = sol
                .active
                .iter()
                .map(|a| ((a.contact.kind, a.contact.key), a.contact.depth))
                .collect();
            s.force = push + sol.contact_force;
            s.torque = torque;
            s.contacts = sol.active.len();
            s.x = sol.x;
            if sol.x != Vector3::zeros() {
                self.deflect(e, &(Translation3::from(sol.x) * tcp0))?;
                moved = true;
            }
        }
        if moved {
            self.refresh_tools()?;
            if dt > 0.0 {
                for ((qd, now), was) in self.qd.iter_mut().zip(&self.q).zip(&before) {
                    *qd += (now - was) / dt;
                }
            }
        }
        Ok(())
    }

    /// Move end effector `e`'s joint group so its tool frame is at `target`, position and
    /// orientation (the deflection translates the tool without turning it; damped least
    /// squares, a few Newton steps, joint limits kept).
    fn deflect(&mut self, e: usize, target: &Isometry3<f64>) -> Result<(), SimError> {
        let group = self.effectors[e].group_dofs.clone();
        if group.is_empty() {
            return Ok(());
        }
        let frame = self.effectors[e].frame;
        let model = self.true_model.as_ref().unwrap_or(&self.robot.model);
        for _ in 0..DEFLECT_ITERATIONS {
            model
                .forward_kinematics(&self.q, &mut self.fk)
                .map_err(|x| robot_err(&self.robot, x))?;
            let now = pose_to_iso(&self.fk.pose(frame).map_err(|x| robot_err(&self.robot, x))?);
            let dp = target.translation.vector - now.translation.vector;
            let dr = (target.rotation * now.rotation.inverse()).scaled_axis();
            if dp.norm() < 1e-10 && dr.norm() < 1e-10 {
                break;
            }
            model
                .frame_jacobian(&self.fk, frame, &mut self.jac)
                .map_err(|x| robot_err(&self.robot, x))?;
            let j = DMatrix::from_fn(6, group.len(), |a, c| self.jac[(a, group[c])]);
            let a = &j * j.transpose() + DMatrix::identity(6, 6) * DEFLECT_DLS_DAMPING.powi(2);
            let Some(inv) = a.try_inverse() else { break };
            let r = DVector::from_vec(vec![dp.x, dp.y, dp.z, dr.x, dr.y, dr.z]);
            let dq: DVector<f64> = j.transpose() * (inv * r);
            for (c, &d) in group.iter().enumerate() {
                self.q[d] = (self.q[d] + dq[c]).clamp(self.lower[d], self.upper[d]);
            }
        }
        Ok(())
    }

    /// Forward kinematics of `q` and every tool pose from it.
    fn refresh_tools(&mut self) -> Result<(), SimError> {
        let model = self.true_model.as_ref().unwrap_or(&self.robot.model);
        model
            .forward_kinematics(&self.q, &mut self.fk)
            .map_err(|x| robot_err(&self.robot, x))?;
        for eff in &mut self.effectors {
            let p = self
                .fk
                .pose(eff.frame)
                .map_err(|x| robot_err(&self.robot, x))?;
            eff.tcp = pose_to_iso(&p);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::hand_side;

    #[test]
    fn hands_map_by_name() {
        assert_eq!(hand_side("left", false), Some(true));
        assert_eq!(hand_side("left_hand", false), Some(true));
        assert_eq!(hand_side("r_gripper", false), Some(false));
        assert_eq!(hand_side("right", false), Some(false));
        assert_eq!(hand_side("flange", true), Some(false));
        assert_eq!(hand_side("flange", false), None);
    }
}
