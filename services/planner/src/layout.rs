//! The optimisation variables of one request: the coordinates of knots `1..K` that are not held
//! (knot-major: knot 1's free coordinates, then knot 2's, ...), then one free angle `θ` per goal
//! frame with a `free_axis` (in goal order), and, in each subproblem, one nonnegative slack per
//! linearised piece after them. Knot 0 (the start) and fixed coordinates are constants.
//!
//! The layout also maps what the constraint modules produce, linearisations over the columns of
//! one knot (its coordinates, then the goal's `θ`), to rows over these variables ([`Piece`]).

use crate::eval::{Goal, Lin};

/// Which variable holds each coordinate of each knot, and each goal's free angle.
pub(crate) struct Layout {
    /// Coordinates per knot.
    pub n: usize,
    /// Knots, the start included.
    pub knots: usize,
    /// The start configuration (knot 0, and the value of every held coordinate).
    pub start: Vec<f64>,
    /// `var_of[k * n + j]`: the variable of coordinate j at knot k (None: held constant).
    var_of: Vec<Option<usize>>,
    /// (knot, coordinate) of each coordinate variable; they come first.
    pub q_vars: Vec<(usize, usize)>,
    /// The variable of each goal's free angle (None: the goal has no free axis).
    goal_theta: Vec<Option<usize>>,
    /// Coordinate and angle variables (slacks not counted).
    pub nvar: usize,
}

impl Layout {
    /// `fixed`: coordinates held at their `start` value at every knot.
    pub fn new(start: &[f64], knots: usize, fixed: &[usize], goals: &[Goal]) -> Layout {
        let n = start.len();
        let mut is_fixed = vec![false; n];
        for &i in fixed {
            is_fixed[i] = true;
        }
        let mut var_of = vec![None; knots * n];
        let mut q_vars = Vec::new();
        for kk in 1..knots {
            for j in 0..n {
                if !is_fixed[j] {
                    var_of[kk * n + j] = Some(q_vars.len());
                    q_vars.push((kk, j));
                }
            }
        }
        let mut nvar = q_vars.len();
        let goal_theta = goals
            .iter()
            .map(|g| {
                g.free_axis.map(|_| {
                    nvar += 1;
                    nvar - 1
                })
            })
            .collect();
        Layout {
            n,
            knots,
            start: start.to_vec(),
            var_of,
            q_vars,
            goal_theta,
            nvar,
        }
    }

    /// The variable of coordinate `j` at knot `knot` (None: a constant).
    pub fn var(&self, knot: usize, j: usize) -> Option<usize> {
        self.var_of[knot * self.n + j]
    }

    /// The variable of goal `goal`'s free angle.
    pub fn theta_var(&self, goal: usize) -> Option<usize> {
        self.goal_theta[goal]
    }

    /// Goal `goal`'s free angle in `x` (0 without a free axis).
    pub fn theta(&self, x: &[f64], goal: usize) -> f64 {
        self.goal_theta[goal].map_or(0.0, |v| x[v])
    }

    /// Whether each goal has a free angle, in goal order.
    pub fn free_angles(&self) -> impl Iterator<Item = bool> + '_ {
        self.goal_theta.iter().map(Option::is_some)
    }

    /// The column of the slack of piece `piece` in a subproblem.
    pub fn slack(&self, piece: usize) -> usize {
        self.nvar + piece
    }

    /// `c + Σ a_i x_i` of `Σ coef · q[knot][j]` over `terms` (knot, j, coef): the held
    /// coordinates folded into the constant `c`.
    pub fn affine(&self, terms: &[(usize, usize, f64)]) -> (f64, Vec<(usize, f64)>) {
        let mut c = 0.0;
        let mut a = Vec::new();
        for &(kk, j, coef) in terms {
            match self.var(kk, j) {
                Some(v) => a.push((v, coef)),
                None => c += coef * self.start[j],
            }
        }
        (c, a)
    }

    /// The full trajectory `q[knot][coordinate]` of `x`.
    pub fn trajectory(&self, x: &[f64]) -> Vec<Vec<f64>> {
        (0..self.knots)
            .map(|kk| {
                (0..self.n)
                    .map(|j| match self.var(kk, j) {
                        Some(v) => x[v],
                        None => self.start[j],
                    })
                    .collect()
            })
            .collect()
    }

    /// `x` of a full trajectory and the goals' angles (missing angles: 0).
    pub fn vars_of(&self, traj: &[Vec<f64>], thetas: &[f64]) -> Vec<f64> {
        let mut x = vec![0.0; self.nvar];
        for (i, (kk, j)) in self.q_vars.iter().enumerate() {
            x[i] = traj[*kk][*j];
        }
        for (g, t) in self.goal_theta.iter().enumerate() {
            if let Some(v) = t {
                x[*v] = thetas.get(g).copied().unwrap_or(0.0);
            }
        }
        x
    }

    /// A linearisation at knot `knot` over that knot's columns (coordinates, then the free angle
    /// `theta_var`) as rows over the variables; zero entries and constants dropped.
    pub fn map(&self, l: Lin, knot: usize, theta_var: Option<usize>) -> Piece {
        let n = self.n;
        let map_row = |row: &mut dyn Iterator<Item = f64>| {
            let mut out = Vec::new();
            for (c, a) in row.enumerate() {
                if a == 0.0 {
                    continue;
                }
                let v = if c < n { self.var(knot, c) } else { theta_var };
                if let Some(v) = v {
                    out.push((v, a));
                }
            }
            out
        };
        match l {
            Lin::Ineq { g, grad } => Piece::Ineq {
                g,
                grad: map_row(&mut grad.iter().copied()),
            },
            Lin::Cone { tol, v, jac } => Piece::Cone {
                tol,
                v: v.iter().copied().collect(),
                rows: (0..jac.nrows())
                    .map(|r| map_row(&mut jac.row(r).iter().copied()))
                    .collect(),
            },
        }
    }
}

/// A linearised piece with its columns mapped to optimisation variables (sparse rows).
#[derive(Debug, Clone)]
pub(crate) enum Piece {
    /// `g + Σ grad_i dx_i <= 0`.
    Ineq { g: f64, grad: Vec<(usize, f64)> },
    /// `‖v + rows · dx‖ <= tol`.
    Cone {
        tol: f64,
        v: Vec<f64>,
        rows: Vec<Vec<(usize, f64)>>,
    },
}

impl Piece {
    /// Violation at the linearisation point.
    pub fn violation(&self) -> f64 {
        match self {
            Piece::Ineq { g, .. } => g.max(0.0),
            Piece::Cone { tol, v, .. } => {
                (v.iter().map(|x| x * x).sum::<f64>().sqrt() - tol).max(0.0)
            }
        }
    }

    /// Violation of the linear model after the step `dx` (over all variables).
    pub fn model_violation(&self, dx: &[f64]) -> f64 {
        let dot = |r: &[(usize, f64)]| r.iter().map(|(i, a)| a * dx[*i]).sum::<f64>();
        match self {
            Piece::Ineq { g, grad } => (g + dot(grad)).max(0.0),
            Piece::Cone { tol, v, rows } => {
                let n2: f64 = v
                    .iter()
                    .zip(rows)
                    .map(|(vi, r)| (vi + dot(r)).powi(2))
                    .sum();
                (n2.sqrt() - tol).max(0.0)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{DMatrix, DVector, Isometry3, Vector3};

    fn goals() -> Vec<Goal> {
        vec![
            Goal {
                pose: Isometry3::identity(),
                free_axis: Some(Vector3::z_axis()),
            },
            Goal::fixed(Isometry3::identity()),
            Goal {
                pose: Isometry3::identity(),
                free_axis: Some(Vector3::x_axis()),
            },
        ]
    }

    /// 3 coordinates, 4 knots, coordinate 1 held: 3 knots x 2 coordinates, then the angles of
    /// goals 0 and 2.
    fn layout() -> Layout {
        Layout::new(&[0.1, 0.2, 0.3], 4, &[1], &goals())
    }

    #[test]
    fn free_coordinates_knot_major_then_free_angles() {
        let l = layout();
        assert_eq!(l.q_vars, [(1, 0), (1, 2), (2, 0), (2, 2), (3, 0), (3, 2)]);
        assert_eq!(l.nvar, 8);
        assert_eq!(
            (l.var(0, 0), l.var(1, 1), l.var(2, 2)),
            (None, None, Some(3))
        );
        assert_eq!(
            (l.theta_var(0), l.theta_var(1), l.theta_var(2)),
            (Some(6), None, Some(7))
        );
        assert_eq!(l.free_angles().collect::<Vec<_>>(), [true, false, true]);
        assert_eq!(l.slack(0), 8);
        assert_eq!(l.slack(5), 13);
    }

    #[test]
    fn trajectory_and_variables_round_trip_with_held_coordinates_at_the_start() {
        let l = layout();
        let x: Vec<f64> = (0..8).map(|i| i as f64).collect();
        let t = l.trajectory(&x);
        assert_eq!(t[0], [0.1, 0.2, 0.3]);
        assert_eq!(t[1], [0.0, 0.2, 1.0]);
        assert_eq!(t[3], [4.0, 0.2, 5.0]);
        assert_eq!(l.vars_of(&t, &[6.0, 0.0, 7.0]), x);
        assert_eq!(
            (l.theta(&x, 0), l.theta(&x, 1), l.theta(&x, 2)),
            (6.0, 0.0, 7.0)
        );
        // Held coordinates and the start fold into the constant.
        let (c, a) = l.affine(&[(2, 0, 2.0), (2, 1, -1.0), (0, 2, 3.0)]);
        assert!((c - (-0.2 + 0.9)).abs() < 1e-15);
        assert_eq!(a, [(2, 2.0)]);
    }

    #[test]
    fn pieces_map_knot_columns_to_variables() {
        let l = layout();
        // Columns: coordinates 0, 1 (held), 2, then θ.
        let cone = Lin::Cone {
            tol: 0.5,
            v: DVector::from_vec(vec![3.0, 4.0]),
            jac: DMatrix::from_row_slice(2, 4, &[1.0, 2.0, 0.0, 4.0, 0.0, 0.0, 5.0, 6.0]),
        };
        let Piece::Cone { tol, v, rows } = l.map(cone, 2, l.theta_var(2)) else {
            panic!("cone expected")
        };
        assert_eq!((tol, v), (0.5, vec![3.0, 4.0]));
        assert_eq!(rows, [vec![(2, 1.0), (7, 4.0)], vec![(3, 5.0), (7, 6.0)]]);
        let p = l.map(
            Lin::Ineq {
                g: 0.25,
                grad: DVector::from_vec(vec![1.0, 1.0, 1.0, 1.0]),
            },
            1,
            None,
        );
        let Piece::Ineq { g, ref grad } = p else {
            panic!("inequality expected")
        };
        assert_eq!((g, grad.clone()), (0.25, vec![(0, 1.0), (1, 1.0)]));
        assert_eq!(p.violation(), 0.25);
        let mut dx = vec![0.0; 8];
        dx[0] = -1.0;
        assert_eq!(p.model_violation(&dx), 0.0);
        let c = l.map(
            Lin::Cone {
                tol: 1.0,
                v: DVector::from_vec(vec![3.0, 4.0]),
                jac: DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            },
            1,
            None,
        );
        assert_eq!(c.violation(), 4.0);
        dx[0] = -3.0;
        assert_eq!(c.model_violation(&dx), 3.0);
    }
}
