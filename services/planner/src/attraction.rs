//! Goal attraction, the cost terms beyond eq. 1 (README "Beyond eq. 1"): weighted squared
//! residuals pulling a frame to the centre of what its constraints allow, at the last knot in
//! the goal frame `F(θ)` or, for a line, at every knot in the world. Each kind is its own type
//! behind [`Attraction`]; they are nonlinear, so at each iterate their residual vectors are
//! linearised (zero-tolerance cones: value and Jacobian) and become Gauss-Newton rows of the
//! cost ([`gauss_newton_rows`]), exact in value at the iterate.

use apprentice_contract::constraints::{AxisRelation, Constraint};
use apprentice_contract::request::{EffectorRequest, LineRequest};
use apprentice_contract::Weights;
use apprentice_robot::nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};
use apprentice_robot::FrameId;

use crate::constraints::{position_cone, rotation_cone, Linearize};
use crate::cost::CostRow;
use crate::eval::{Goal, Lin};
use crate::geom::FrameEval;
use crate::layout::Piece;

/// One kind of attraction: its residual vectors at a frame (as zero-tolerance cones, in the
/// columns of `fe`) and the weight of each.
pub(crate) trait Attraction {
    fn residuals(&self, fe: &FrameEval) -> Vec<(Lin, f64)>;
}

/// An attraction of one robot frame, seen from goal `goal` (an index into the problem's goals;
/// None: the world).
pub(crate) struct AttractionTerm {
    pub frame: FrameId,
    pub goal: Option<usize>,
    /// At every optimised knot (a line) or only at the last.
    pub every_knot: bool,
    pub pull: Box<dyn Attraction>,
}

/// The attraction terms of an effector (its frame `frame`, goal index `goal`, resolved goal
/// frame `goal_frame`), in this order: the demonstrated mean position, its orientation (only
/// where no CAD lock shapes it: with one lock the spin about it was demonstrated free, its mean
/// is arbitrary; with two the locks' own terms hold it), each CAD lock's exact direction, the
/// line's centre. All without constraints except the line; a zero weight leaves its terms out.
pub(crate) fn for_effector(
    e: &EffectorRequest,
    frame: FrameId,
    goal: usize,
    goal_frame: &Goal,
    w: &Weights,
) -> Vec<AttractionTerm> {
    let at_goal = |pull: Box<dyn Attraction>| AttractionTerm {
        frame,
        goal: Some(goal),
        every_knot: false,
        pull,
    };
    let mut out = Vec::new();
    let nominal = goal_frame.pose.inverse() * e.nominal_world.iso();
    let constrained = !e.constraints.is_empty();
    if w.goal_position > 0.0 && constrained {
        out.push(at_goal(Box::new(ToPosition {
            point: nominal.translation.vector,
            weight: w.goal_position,
        })));
    }
    let locked = e
        .constraints
        .iter()
        .any(|c| matches!(c, Constraint::AxisLock(_)));
    if w.goal_orientation > 0.0 && constrained && !locked {
        out.push(at_goal(Box::new(ToOrientation {
            rotation: nominal.rotation,
            weight: w.goal_orientation,
        })));
    }
    if w.goal_axis > 0.0 {
        for c in &e.constraints {
            if let Constraint::AxisLock(l) = c {
                let a = Vector3::from(l.effector_axis).normalize();
                let b = Vector3::from(l.frame_axis).normalize();
                let weight = w.goal_axis;
                out.push(at_goal(match l.relation {
                    AxisRelation::Parallel => Box::new(ToParallel { a, b, weight }),
                    AxisRelation::Perpendicular => Box::new(ToPerpendicular { a, b, weight }),
                }));
            }
        }
    }
    if let Some(line) = &e.line {
        if w.goal_position > 0.0 {
            out.push(AttractionTerm {
                frame,
                goal: None,
                every_knot: true,
                pull: Box::new(ToLine::new(line, w.goal_position, w.goal_axis)),
            });
        }
    }
    out
}

/// The rows `weight · (v_i + J_i dx)²` of linearised residuals whose columns `map` has mapped to
/// variables, written around the iterate `x` (`c = v_i − J_i x`), appended to `into`.
pub(crate) fn gauss_newton_rows(
    residuals: impl IntoIterator<Item = (Piece, f64)>,
    x: &[f64],
    into: &mut Vec<CostRow>,
) {
    for (piece, weight) in residuals {
        if let Piece::Cone { v, rows, .. } = piece {
            for (vi, a_row) in v.into_iter().zip(rows) {
                let at_x: f64 = a_row.iter().map(|(i, c)| c * x[*i]).sum();
                into.push(CostRow {
                    c: vi - at_x,
                    a: a_row,
                    weight,
                });
            }
        }
    }
}

/// `w‖p_ee − p‖²`: the demonstrated mean position (in the goal frame).
struct ToPosition {
    point: Vector3<f64>,
    weight: f64,
}

impl Attraction for ToPosition {
    fn residuals(&self, fe: &FrameEval) -> Vec<(Lin, f64)> {
        vec![(position_cone(fe, &self.point, 0.0), self.weight)]
    }
}

/// `w‖log(R⁻¹ R_ee)‖²`: the demonstrated mean orientation.
struct ToOrientation {
    rotation: UnitQuaternion<f64>,
    weight: f64,
}

impl Attraction for ToOrientation {
    fn residuals(&self, fe: &FrameEval) -> Vec<(Lin, f64)> {
        vec![(rotation_cone(fe, &self.rotation, 0.0), self.weight)]
    }
}

/// `w‖R_ee a − b‖²`: a parallel CAD lock at its exact direction.
struct ToParallel {
    a: Vector3<f64>,
    b: Vector3<f64>,
    weight: f64,
}

impl Attraction for ToParallel {
    fn residuals(&self, fe: &FrameEval) -> Vec<(Lin, f64)> {
        let jw = fe.jac.rows(3, 3);
        let u = fe.pose.rotation * self.a;
        // d(R a) = ω × (R a) = -[R a]× ω.
        let j = -(u.cross_matrix() * jw);
        vec![(
            Lin::Cone {
                tol: 0.0,
                v: DVector::from_vec((u - self.b).iter().copied().collect()),
                jac: DMatrix::from_fn(3, j.ncols(), |r, c| j[(r, c)]),
            },
            self.weight,
        )]
    }
}

/// `w((R_ee a)·b)²`: a perpendicular CAD lock at exactly 90°.
struct ToPerpendicular {
    a: Vector3<f64>,
    b: Vector3<f64>,
    weight: f64,
}

impl Attraction for ToPerpendicular {
    fn residuals(&self, fe: &FrameEval) -> Vec<(Lin, f64)> {
        let jw = fe.jac.rows(3, 3);
        let u = fe.pose.rotation * self.a;
        // d(u·b) = (u × b)·ω.
        let g = u.cross(&self.b).transpose() * jw;
        vec![(
            Lin::Cone {
                tol: 0.0,
                v: DVector::from_vec(vec![u.dot(&self.b)]),
                jac: DMatrix::from_fn(1, g.ncols(), |_, c| g[c]),
            },
            self.weight,
        )]
    }
}

/// A move-in-line's own cones at zero tolerance, at every knot: the lateral offset from the line
/// (`weight`) and the rotation from its start orientation (`rotation_weight`).
struct ToLine {
    centre: LineRequest,
    weight: f64,
    rotation_weight: f64,
}

impl ToLine {
    fn new(line: &LineRequest, weight: f64, rotation_weight: f64) -> ToLine {
        let mut centre = line.clone();
        centre.constraint.lateral_tolerance_m = 0.0;
        centre.constraint.orientation_tolerance_rad =
            line.constraint.orientation_tolerance_rad.map(|_| 0.0);
        ToLine {
            centre,
            weight,
            rotation_weight,
        }
    }
}

impl Attraction for ToLine {
    fn residuals(&self, fe: &FrameEval) -> Vec<(Lin, f64)> {
        self.centre
            .linearize(fe)
            .into_iter()
            .filter(|l| matches!(l, Lin::Cone { .. }))
            .enumerate()
            .map(|(i, l)| {
                let w = if i == 0 {
                    self.weight
                } else {
                    self.rotation_weight
                };
                (l, w)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::fd;
    use crate::fixtures;
    use apprentice_contract::constraints::{AxisLock, FrameRef, GoalFrame, Gripper, PoseTarget};
    use apprentice_contract::Pose;
    use apprentice_robot::nalgebra::{Isometry3, Unit};

    fn line() -> LineRequest {
        fixtures::line(0.01, 0.05)
    }

    /// Every attraction residual's Jacobian (the coordinates and the goal's free angle) equals
    /// central differences.
    #[test]
    fn attraction_jacobians_match_finite_differences() {
        let r = fd::iiwa();
        let goal = Goal {
            pose: Isometry3::translation(0.5, 0.1, 0.4),
            free_axis: Some(Unit::new_normalize(Vector3::new(0.0, 0.3, 1.0))),
        };
        let a = Vector3::new(0.0, 0.0, 1.0);
        let b = Vector3::new(-0.6, 0.0, -0.8);
        let weight = 1.0;
        let kinds: [(&str, Box<dyn Attraction>); 5] = [
            (
                "position",
                Box::new(ToPosition {
                    point: Vector3::new(0.1, -0.2, 0.3),
                    weight,
                }),
            ),
            (
                "orientation",
                Box::new(ToOrientation {
                    rotation: UnitQuaternion::from_euler_angles(0.4, -0.2, 1.0),
                    weight,
                }),
            ),
            ("parallel", Box::new(ToParallel { a, b, weight })),
            ("perpendicular", Box::new(ToPerpendicular { a, b, weight })),
            ("line", Box::new(ToLine::new(&line(), weight, 2.0))),
        ];
        for (name, pull) in kinds {
            for q in [
                [0.0, 0.6, 0.0, -1.6, 0.0, 0.95, 0.0],
                [0.3, 0.2, -0.4, -1.0, 0.5, 0.3, 0.2],
            ] {
                let err = fd::check(&r, "iiwa_link_ee", &goal, 0.7, &q, |fe| {
                    pull.residuals(fe).into_iter().map(|(l, _)| l).collect()
                });
                assert!(err < 1e-5, "{name}: {err}");
            }
        }
    }

    /// The line's two residuals: its lateral offset (weight) and rotation (rotation weight),
    /// both zero on the line at the start orientation.
    #[test]
    fn line_residuals_are_its_offset_and_rotation() {
        let l = line();
        let pull = ToLine::new(&l, 3.0, 2.0);
        let on = FrameEval {
            pose: Isometry3::from_parts(
                (0.5 * (l.start.translation() + l.end.translation())).into(),
                l.start.rotation(),
            ),
            jac: DMatrix::zeros(6, 8),
        };
        let res = pull.residuals(&on);
        assert_eq!(res.iter().map(|r| r.1).collect::<Vec<_>>(), [3.0, 2.0]);
        assert!(res.iter().all(|(lin, _)| lin.violation() < 1e-12));
        let mut off = on.clone();
        off.pose.translation.vector.x += 0.03;
        assert!((pull.residuals(&off)[0].0.violation() - 0.03).abs() < 1e-12);
    }

    /// Which terms an effector gets, in order, by its constraints and the weights.
    #[test]
    fn an_effector_gets_its_terms_by_constraints_and_weights() {
        let lock = |relation| {
            Constraint::AxisLock(AxisLock {
                effector_axis: [0.0, 0.0, 1.0],
                frame_axis: [1.0, 0.0, 0.0],
                relation,
                tolerance_rad: 0.1,
            })
        };
        let target = Constraint::PoseTarget(PoseTarget {
            pose: Pose::IDENTITY,
            position_tolerance_m: 0.01,
            orientation_tolerance_rad: None,
        });
        let mut e = EffectorRequest {
            role: "r".into(),
            ee_frame: "iiwa_link_ee".into(),
            goal: GoalFrame {
                frame: FrameRef::World,
                free_axis: None,
            },
            constraints: vec![target.clone()],
            nominal_world: Pose::IDENTITY,
            gripper: Gripper::Open,
            hold: false,
            line: Some(line()),
        };
        let frame = fd::iiwa().model.frame_id("iiwa_link_ee").unwrap();
        let goal = Goal::fixed(Isometry3::identity());
        let count = |e: &EffectorRequest, w: &Weights| {
            let t = for_effector(e, frame, 2, &goal, w);
            let every: Vec<bool> = t.iter().map(|t| t.every_knot).collect();
            assert!(t
                .iter()
                .all(|t| t.goal == if t.every_knot { None } else { Some(2) }));
            every
        };
        let w = Weights::default();
        // position, orientation, line
        assert_eq!(count(&e, &w), [false, false, true]);
        // with two locks: position, two lock directions, line (no orientation)
        e.constraints = vec![
            target,
            lock(AxisRelation::Parallel),
            lock(AxisRelation::Perpendicular),
        ];
        assert_eq!(count(&e, &w), [false, false, false, true]);
        // eq. 1 alone: nothing
        let eq1 = Weights {
            goal_position: 0.0,
            goal_axis: 0.0,
            goal_orientation: 0.0,
            ..w
        };
        assert!(count(&e, &eq1).is_empty());
        // no constraints and no line: nothing to centre in
        e.constraints.clear();
        e.line = None;
        assert!(count(&e, &Weights::default()).is_empty());
    }
}
