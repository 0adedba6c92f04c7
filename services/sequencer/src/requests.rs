//! Request building: the task model on this robot as planner requests. A step's request against
//! the perceived objects and the measured hands; the common parts of every request (start,
//! duration, knots, held arms, balance, seed); a nudge's short plan; the rest of a step after a
//! correction; and the hands kept in place at every knot.

use crate::config::SequencerConfig;
use crate::kin::Measured;
use crate::SequencerError;
use apprentice_contract::{
    Balance, Constraint, EffectorMap, EffectorRequest, FrameRef, GoalFrame, Gripper,
    KnotConstraint, PlanRequest, Pose, PoseTarget, SegmentRequest, SolverOptions, TaskModel,
};
use apprentice_robot::Robot;
use std::collections::{BTreeMap, BTreeSet};

/// What is stepped: a task model, the robot that performs it, and how the robot realises the
/// model's roles.
#[derive(Debug, Clone)]
pub(crate) struct Task {
    pub robot: Robot,
    pub model: TaskModel,
    pub map: EffectorMap,
}

impl Task {
    pub fn num_steps(&self) -> usize {
        self.model.steps.len()
    }

    /// Objects the goals of step `step` refer to.
    pub fn step_objects(&self, step: usize) -> Vec<String> {
        let mut v: Vec<String> = self
            .model
            .steps
            .get(step)
            .into_iter()
            .flat_map(|s| s.effectors.iter())
            .filter_map(|e| match &e.goal.frame {
                FrameRef::Object { name } => Some(name.clone()),
                _ => None,
            })
            .collect();
        v.sort();
        v.dedup();
        v
    }

    /// The robot's tool frame of effector `name`, or `name` itself when it is not an effector's
    /// name (it is then taken for a frame).
    pub fn tool_frame(&self, name: &str) -> String {
        self.robot
            .end_effector(name)
            .and_then(|e| self.robot.model.frames().get(e.frame.index()))
            .map(|f| f.name.clone())
            .unwrap_or_else(|| name.to_string())
    }

    /// The request of step `step` against the known object poses and the hands as measured (so
    /// a step relative to the previous keyframe starts from where the hand really is); `grasps`:
    /// per role holding an object, measured − planned tool position when it closed. None past
    /// the last step.
    pub fn segment(
        &self,
        step: usize,
        poses: Option<&BTreeMap<String, Pose>>,
        measured: &Measured,
        grasps: &BTreeMap<String, [f64; 3]>,
    ) -> Result<Option<SegmentRequest>, SequencerError> {
        let Some(one) = self.model.steps.get(step) else {
            return Ok(None);
        };
        let m = &self.model;
        let model = TaskModel {
            name: m.name.clone(),
            roles: m.roles.clone(),
            objects: m.objects.clone(),
            matches: m.matches.clone(),
            steps: vec![one.clone()],
        };
        let mut hands = BTreeMap::new();
        for (role, b) in &self.map.effectors {
            let ee = measured.pose(&self.robot, &b.frame)?;
            hands.insert(role.clone(), ee.compose(&b.hand_to_ee.inverse()));
        }
        let empty = BTreeMap::new();
        let poses = poses.unwrap_or(&empty);
        let seg = model
            .plan_requests_holding(poses, &hands, &self.map, grasps)
            .map_err(|e| SequencerError::Task {
                message: e.to_string(),
            })?
            .into_iter()
            .next();
        Ok(seg.map(|mut s| {
            s.step = step;
            s
        }))
    }

    /// `ee_frame` kept at its measured pose (1 mm, 0.01 rad) at every knot of a plan.
    pub fn kept_in_place(
        &self,
        measured: &Measured,
        name: &str,
        ee_frame: &str,
    ) -> Option<KnotConstraint> {
        let here = measured.pose(&self.robot, ee_frame).ok()?;
        Some(KnotConstraint {
            target_frame: format!("held:{name}"),
            ee_frame: ee_frame.to_string(),
            goal: GoalFrame {
                frame: FrameRef::World,
                free_axis: None,
            },
            constraints: vec![Constraint::PoseTarget(PoseTarget {
                pose: here,
                position_tolerance_m: 1e-3,
                orientation_tolerance_rad: Some(0.01),
            })],
            knots: Vec::new(),
        })
    }

    /// What every request of step `step` has: the measured start (clamped to the limits), a
    /// duration from the farthest goal, the knots, arms not in the request held, balance for a
    /// robot with support contacts, and the seed of attempt `attempt`.
    pub fn base_request(
        &self,
        cfg: &SequencerConfig,
        measured: &Measured,
        step: usize,
        attempt: u32,
        effectors: Vec<EffectorRequest>,
    ) -> PlanRequest {
        let robot = &self.robot;
        // A balancing robot moves its pelvis with every motion: a hand that only holds an
        // object where it is (the box while the other hand pulls the cylinder out of it) must
        // be kept there at every knot, or the object moves with the pelvis (atlas's held box
        // drifted 5-10 mm during extractions).
        let balancing = !robot.support_contacts.is_empty();
        let knot_constraints: Vec<KnotConstraint> = effectors
            .iter()
            .filter(|e| {
                balancing && e.hold && e.gripper == Gripper::Closed && e.constraints.is_empty()
            })
            .filter_map(|e| self.kept_in_place(measured, &e.role, &e.ee_frame))
            .collect();
        let mut dist: f64 = 0.0;
        for e in &effectors {
            if let Ok(p) = measured.pose(robot, &e.ee_frame) {
                dist = dist.max((p.translation() - e.nominal_world.translation()).norm());
            }
        }
        let duration = (dist / cfg.tool_speed_mps).max(cfg.min_duration_s);
        let used: Vec<&str> = effectors.iter().map(|e| e.ee_frame.as_str()).collect();
        let idle: Vec<_> = robot
            .end_effectors
            .iter()
            .filter(|e| {
                !used
                    .iter()
                    .any(|u| robot.end_effector_at(u).is_some_and(|x| x.name == e.name))
            })
            .collect();
        // With collision avoidance (and not balancing) an idle arm is free, its fingers held,
        // instead of its group being held (issue 18): the torso is not in that group, and
        // dual_arm's pick plans turn it by up to 1.2 rad, sweeping the idle left hand (parked
        // 3 cm above the container's rim) through the container's walls, which made every such
        // plan infeasible. Holding the torso too left the drop unreachable (pick-drop 1/10
        // without the term; with it the right forearm 8-10 cm into the torso), and keeping the
        // idle hand in place at every knot left it over the container the right hand drops
        // into (step 4 infeasible by 10-11 cm). Free, the idle arm moves out of the way, the
        // term keeping it clear of everything. Without the term the arm's group is held as
        // before (and the fingers are free, as before).
        let keep_idle = cfg.collision.is_some() && !balancing;
        let mut fixed_groups = Vec::new();
        let mut fixed = BTreeSet::new();
        for e in &idle {
            if keep_idle {
                fixed.extend(e.gripper_dofs.iter().copied());
            } else if let Some(g) = &e.group {
                fixed_groups.push(g.clone());
            }
        }
        let fixed_joints = fixed
            .into_iter()
            .filter_map(|i: usize| robot.model.dofs().get(i).map(|d| d.name.clone()))
            .collect();
        PlanRequest {
            robot: robot.name.clone(),
            task: self.model.name.clone(),
            step,
            // The measured state is f32 on the wire: a joint at its limit may read just past it.
            start: measured
                .q()
                .iter()
                .zip(
                    robot
                        .model
                        .lower_limits()
                        .iter()
                        .zip(robot.model.upper_limits()),
                )
                .map(|(v, (lo, hi))| v.clamp(*lo, *hi))
                .collect(),
            effectors,
            knot_constraints,
            circles: Vec::new(),
            num_knots: if balancing {
                cfg.balance_knots
            } else {
                cfg.num_knots
            },
            duration_s: Some(duration),
            fixed_joints,
            fixed_groups,
            balance: balancing.then(|| Balance {
                margin_m: 0.02,
                contacts: Vec::new(),
            }),
            nominal: None,
            weights: cfg.weights.clone(),
            options: SolverOptions {
                seed: cfg.plan_seed + u64::from(attempt),
                time_budget_s: cfg.plan_budget_s,
                joint_limit_margin: cfg.joint_limit_margin_rad,
                ..Default::default()
            },
            collision: None,
        }
    }

    /// A nudge's request: tool frame `frame` to `goal` (world; 0.5 mm, 0.01 rad) in the shortest
    /// segment, from the measured state. It moves that arm alone: on a fixed-base robot every
    /// other joint group is held; a balancing robot keeps its pelvis, back and legs free for
    /// balance and its other hands in place at every knot instead.
    #[allow(clippy::too_many_arguments)]
    pub fn nudge_request(
        &self,
        cfg: &SequencerConfig,
        measured: &Measured,
        step: usize,
        attempt: u32,
        frame: &str,
        goal: Pose,
        gripper: Gripper,
    ) -> PlanRequest {
        let robot = &self.robot;
        let eff = EffectorRequest::to_world_pose(frame, goal, gripper);
        let mut req = self.base_request(cfg, measured, step, attempt, vec![eff]);
        req.duration_s = Some(cfg.min_duration_s);
        // A shared joint (a torso) would move the other hand, whose own error then changes
        // (nudges of two hands in turn diverged).
        let own = robot.end_effector_at(frame).and_then(|e| e.group.clone());
        if !robot.support_contacts.is_empty() {
            // With pelvis, back and legs held, corrections were infeasible by 1-2 mm of support
            // margin.
            req.fixed_groups.clear();
            for other in robot.end_effectors.iter() {
                let Some(f) = robot.model.frames().get(other.frame.index()) else {
                    continue;
                };
                if f.name == frame {
                    continue;
                }
                req.knot_constraints
                    .extend(self.kept_in_place(measured, &other.name, &f.name));
            }
        } else if let Some(own) = own {
            let floating = robot.model.floating_base();
            req.fixed_groups = robot
                .joint_groups
                .iter()
                .filter(|g| g.name != own)
                // the floating base is not held as a group (a balancing robot's balance
                // constraint governs it)
                .filter(|g| {
                    !g.dofs
                        .iter()
                        .any(|d| floating.is_some_and(|f| f.contains(d)))
                })
                .map(|g| g.name.clone())
                .collect();
        }
        req
    }
}

/// The rest of a step after a correction: the step as resolved when it started (goals relative
/// to the previous keyframe stay where they were), its lines now starting at the measured tool
/// poses.
pub(crate) fn rest_of_step(
    robot: &Robot,
    seg: &SegmentRequest,
    measured: &Measured,
) -> SegmentRequest {
    let mut seg = seg.clone();
    for e in &mut seg.effectors {
        if let (Some(line), Ok(p)) = (e.line.as_mut(), measured.pose(robot, &e.ee_frame)) {
            line.start = p;
        }
    }
    seg
}
