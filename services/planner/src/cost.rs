//! The cost as weighted squared residuals `Σ w (c + aᵀx)²`: eq. 1's nominal, velocity and
//! acceleration terms (exact, constant: built once per request), plus the Gauss-Newton rows of the
//! goal attraction ([`crate::attraction`]), which are rebuilt at every iterate and passed in as
//! `nl`. The value, gradient and Hessian below cover both.

use std::collections::BTreeMap;

use apprentice_contract::Weights;

use crate::layout::Layout;

/// One squared residual of the cost: `weight · (c + Σ a_i x_i)²`.
#[derive(Debug, Clone)]
pub(crate) struct CostRow {
    pub c: f64,
    pub a: Vec<(usize, f64)>,
    pub weight: f64,
}

impl CostRow {
    fn value_at(&self, x: &[f64]) -> f64 {
        self.c + self.a.iter().map(|(i, a)| a * x[*i]).sum::<f64>()
    }
}

/// Eq. 1 (Pérez-D'Arpino & Shah) over the knots of `layout`:
/// `Σ_{k>=1} w_n‖q_k − q_nom‖² + Σ w_v‖(q_{k+1}−q_k)/dt‖² + Σ w_a‖(q_{k+1}−2q_k+q_{k−1})/dt²‖²`.
pub(crate) struct Cost {
    /// The constant (eq. 1) rows.
    pub rows: Vec<CostRow>,
    nvar: usize,
}

impl Cost {
    /// Rows with a zero weight or no variable (a held coordinate) are left out.
    pub fn eq1(layout: &Layout, nominal: &[f64], w: &Weights, dt: f64) -> Cost {
        let (k, n) = (layout.knots, layout.n);
        let mut rows = Vec::new();
        let mut push = |(c, a): (f64, Vec<(usize, f64)>), weight: f64| {
            if !a.is_empty() && weight > 0.0 {
                rows.push(CostRow { c, a, weight });
            }
        };
        for kk in 1..k {
            for (j, nom) in nominal.iter().enumerate() {
                let (c, a) = layout.affine(&[(kk, j, 1.0)]);
                push((c - nom, a), w.nominal);
            }
        }
        for kk in 0..k - 1 {
            for j in 0..n {
                push(
                    layout.affine(&[(kk + 1, j, 1.0 / dt), (kk, j, -1.0 / dt)]),
                    w.velocity,
                );
            }
        }
        for kk in 1..k.saturating_sub(1) {
            for j in 0..n {
                let s = 1.0 / (dt * dt);
                push(
                    layout.affine(&[(kk + 1, j, s), (kk, j, -2.0 * s), (kk - 1, j, s)]),
                    w.acceleration,
                );
            }
        }
        Cost {
            rows,
            nvar: layout.nvar,
        }
    }

    /// The cost at `x`: eq. 1 plus the nonlinear rows `nl` linearised at `x` (exact there).
    pub fn value(&self, x: &[f64], nl: &[CostRow]) -> f64 {
        self.rows
            .iter()
            .chain(nl)
            .map(|r| r.weight * r.value_at(x).powi(2))
            .sum()
    }

    /// Gradient of the cost at `x` (with the nonlinear rows linearised at `x`).
    pub fn gradient(&self, x: &[f64], nl: &[CostRow]) -> Vec<f64> {
        let mut g = vec![0.0; self.nvar];
        for r in self.rows.iter().chain(nl) {
            let v = r.value_at(x);
            for (i, a) in &r.a {
                g[*i] += 2.0 * r.weight * v * a;
            }
        }
        g
    }

    /// Hessian of the constant eq. 1 part (upper triangle).
    pub fn hessian(&self) -> BTreeMap<(usize, usize), f64> {
        let mut h = BTreeMap::new();
        add_hessian(&self.rows, &mut h);
        h
    }
}

/// Adds the (Gauss-Newton) Hessian `Σ 2w aaᵀ` of `rows` to `into` (upper-triangle triplets).
pub(crate) fn add_hessian(rows: &[CostRow], into: &mut BTreeMap<(usize, usize), f64>) {
    for r in rows {
        for (i, a) in &r.a {
            for (j, b) in &r.a {
                if i <= j {
                    *into.entry((*i, *j)).or_insert(0.0) += 2.0 * r.weight * a * b;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::eval::Goal;

    const NOMINAL: [f64; 2] = [0.4, -0.3];

    /// 2 coordinates (the second held), 4 knots, dt 0.5.
    fn setup() -> (Layout, Cost, Weights) {
        let layout = Layout::new(&[0.1, -0.3], 4, &[1], &[] as &[Goal]);
        let w = Weights {
            nominal: 2.0,
            velocity: 3.0,
            acceleration: 0.5,
            ..Weights::default()
        };
        // The held coordinate's nominal is its start value, so eq. 1 has no constant part.
        let cost = Cost::eq1(&layout, &NOMINAL, &w, 0.5);
        (layout, cost, w)
    }

    /// Eq. 1 written directly on the trajectory.
    fn eq1_direct(traj: &[Vec<f64>], nominal: &[f64], w: &Weights, dt: f64) -> f64 {
        let sq = |v: f64| v * v;
        let n = nominal.len();
        let mut f = 0.0;
        for q in &traj[1..] {
            f += w.nominal * (0..n).map(|j| sq(q[j] - nominal[j])).sum::<f64>();
        }
        for p in traj.windows(2) {
            f += w.velocity * (0..n).map(|j| sq((p[1][j] - p[0][j]) / dt)).sum::<f64>();
        }
        for p in traj.windows(3) {
            let acc = |j: usize| (p[2][j] - 2.0 * p[1][j] + p[0][j]) / (dt * dt);
            f += w.acceleration * (0..n).map(|j| sq(acc(j))).sum::<f64>();
        }
        f
    }

    #[test]
    fn rows_equal_eq1_on_the_trajectory() {
        let (layout, cost, w) = setup();
        let x = [0.7, -0.2, 1.1];
        let direct = eq1_direct(&layout.trajectory(&x), &NOMINAL, &w, 0.5);
        let f = cost.value(&x, &[]);
        assert!((f - direct).abs() < 1e-12 * direct, "{f} vs {direct}");
        // 3 nominal + 3 velocity + 2 acceleration rows for the free coordinate; none for the
        // held one (no variable in any of its rows).
        assert_eq!(cost.rows.len(), 8);
        // A zero weight drops its rows.
        let c0 = Cost::eq1(
            &layout,
            &NOMINAL,
            &Weights {
                velocity: 0.0,
                ..w.clone()
            },
            0.5,
        );
        assert_eq!(c0.rows.len(), 5);
    }

    #[test]
    fn gradient_and_hessian_match_finite_differences() {
        let (_, cost, _) = setup();
        let x = [0.7, -0.2, 1.1];
        // A nonlinear row as the attraction passes one in: 10 (0.3 + x0 − 2 x2)².
        let nl = [CostRow {
            c: 0.3,
            a: vec![(0, 1.0), (2, -2.0)],
            weight: 10.0,
        }];
        let g = cost.gradient(&x, &nl);
        let mut h = cost.hessian();
        add_hessian(&nl, &mut h);
        let e = 1e-6;
        for i in 0..3 {
            let (mut xp, mut xm) = (x, x);
            xp[i] += e;
            xm[i] -= e;
            let fd = (cost.value(&xp, &nl) - cost.value(&xm, &nl)) / (2.0 * e);
            assert!(
                (fd - g[i]).abs() < 1e-5 * (1.0 + g[i].abs()),
                "{i}: {fd} {}",
                g[i]
            );
            let gp = cost.gradient(&xp, &nl);
            let gm = cost.gradient(&xm, &nl);
            for j in 0..3 {
                let fd = (gp[j] - gm[j]) / (2.0 * e);
                let an = h.get(&(i.min(j), i.max(j))).copied().unwrap_or(0.0);
                assert!(
                    (fd - an).abs() < 1e-4 * (1.0 + an.abs()),
                    "({i},{j}): {fd} {an}"
                );
            }
        }
    }
}
