//! The use case of the PPCA paper (issue 16) as data: the cell's geometry, the human-like
//! demonstration generator, the 18 targets and the success test, shared by
//! `apprentice ppca experiment` / `teach` (in process) and the run over the bus
//! (`tests/ppca_bus.rs`).
//!
//! Scene (metres, robot base frame of iiwa14): a pick area around (0.45, -0.40, 0.20); a wall
//! across y in [-0.05, 0.05] up to z = 0.32 between it and the workspace rectangle x in
//! [0.40, 0.70], y in [0.15, 0.45] at table height z = 0.10, where the holes are.
//!
//! Human-like demonstration generator (seeded): start at the pick point jittered by 1 cm; lift
//! 8-12 cm; cross the wall at a peak height of 0.36-0.44 m placed 40-60 % of the way in y;
//! come down over the hole to 6 cm above an approach point 6-10 cm above it and descend
//! vertically into it (end at the hole's top, z = 0.10). The control points are joined by a Catmull-Rom spline (smooth), a low-frequency wobble
//! of up to 5 mm per axis is added (two sine modes, random phases), and the result is sampled
//! at 150-250 unevenly spaced points (varying speed). Demonstrated holes are drawn uniformly in
//! the rectangle.
//!
//! Targets: 18 holes on a 6 x 3 grid over the rectangle, each jittered by up to 1.5 cm (none is
//! a demonstrated hole). A model from the first N demonstrations is bent to each target with
//! `apprentice_control::ppca::PpcaReference` (2 s of its first-order end-to-target task, τ =
//! 0.125 s); success as the paper defines it: the path enters the cylinder above the hole
//! (h = 6 cm, r = 2 cm, from the hole's top up) through its top face, i.e. the first sample of
//! the path inside the cylinder comes from above its top disc, crossing it within 2 cm of the
//! axis.

use apprentice_contract::PpcaModel;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const RECT: ([f64; 2], [f64; 2]) = ([0.40, 0.70], [0.15, 0.45]);
pub const TABLE_Z: f64 = 0.10;
pub const CYL_H: f64 = 0.06;
pub const CYL_R: f64 = 0.02;

/// A point, metres.
pub type P3 = [f64; 3];

fn catmull_rom(ctrl: &[P3], per_segment: usize) -> Vec<P3> {
    let mut out = Vec::new();
    let get = |i: isize| ctrl[i.clamp(0, ctrl.len() as isize - 1) as usize];
    for i in 0..ctrl.len() - 1 {
        let (p0, p1, p2, p3) = (
            get(i as isize - 1),
            get(i as isize),
            get(i as isize + 1),
            get(i as isize + 2),
        );
        for k in 0..per_segment {
            let t = k as f64 / per_segment as f64;
            let (t2, t3) = (t * t, t * t * t);
            let mut p = [0.0; 3];
            for c in 0..3 {
                p[c] = 0.5
                    * (2.0 * p1[c]
                        + (-p0[c] + p2[c]) * t
                        + (2.0 * p0[c] - 5.0 * p1[c] + 4.0 * p2[c] - p3[c]) * t2
                        + (-p0[c] + 3.0 * p1[c] - 3.0 * p2[c] + p3[c]) * t3);
            }
            out.push(p);
        }
    }
    out.push(ctrl[ctrl.len() - 1]);
    out
}

/// One human-like demonstration from the pick area to `hole` (see the module doc).
pub fn demonstration(rng: &mut ChaCha8Rng, hole: [f64; 2]) -> Vec<Vec<f64>> {
    let j = |rng: &mut ChaCha8Rng, a: f64| rng.gen_range(-a..a);
    let start = [
        0.45 + j(rng, 0.01),
        -0.40 + j(rng, 0.01),
        0.20 + j(rng, 0.01),
    ];
    let lift = rng.gen_range(0.08..0.12);
    let peak = rng.gen_range(0.36..0.44);
    let frac = rng.gen_range(0.4..0.6);
    let above = rng.gen_range(0.06..0.10);
    let end = [hole[0], hole[1], TABLE_Z];
    let mid_y = start[1] + frac * (end[1] - start[1]);
    let mid_x = 0.5 * (start[0] + end[0]) + j(rng, 0.03);
    let ctrl = [
        start,
        [start[0], start[1], start[2] + lift],
        [mid_x, mid_y, peak],
        [end[0], end[1], TABLE_Z + above + 0.06],
        [end[0], end[1], TABLE_Z + above],
        [end[0], end[1], TABLE_Z + 0.5 * above],
        end,
    ];
    let dense = catmull_rom(&ctrl, 60);
    let amp: Vec<f64> = (0..6).map(|_| rng.gen_range(0.0..0.005)).collect();
    let ph: Vec<f64> = (0..6)
        .map(|_| rng.gen_range(0.0..std::f64::consts::TAU))
        .collect();
    let n = dense.len();
    // Wobble vanishing at both ends (sin(π u) envelope) so start and hole stay exact.
    let wob: Vec<P3> = (0..n)
        .map(|i| {
            let u = i as f64 / (n - 1) as f64;
            let env = (std::f64::consts::PI * u).sin();
            let mut w = [0.0; 3];
            for c in 0..3 {
                w[c] = env
                    * (amp[c] * (std::f64::consts::TAU * u + ph[c]).sin()
                        + amp[c + 3] * (2.0 * std::f64::consts::TAU * u + ph[c + 3]).sin());
            }
            // The vertical descent (below 6 cm over the approach point) has no wobble.
            if u > 0.5 && dense[i][2] < TABLE_Z + above + 0.06 {
                w = [0.0; 3];
            }
            w
        })
        .collect();
    // Uneven resampling: a random speed profile.
    let samples = rng.gen_range(150..250);
    let warp = rng.gen_range(0.6..1.6);
    (0..samples)
        .map(|k| {
            let u = (k as f64 / (samples - 1) as f64).powf(warp);
            let x = u * (n - 1) as f64;
            let i = (x.floor() as usize).min(n - 2);
            let t = x - i as f64;
            (0..3)
                .map(|c| {
                    let a = dense[i][c] + wob[i][c];
                    let b = dense[i + 1][c] + wob[i + 1][c];
                    a + t * (b - a)
                })
                .collect()
        })
        .collect()
}

/// The 18 targets: a jittered 6 x 3 grid over the rectangle.
pub fn targets(rng: &mut ChaCha8Rng) -> Vec<[f64; 2]> {
    let (xs, ys) = RECT;
    let mut out = Vec::new();
    for a in 0..6 {
        for b in 0..3 {
            let x = xs[0] + (xs[1] - xs[0]) * (a as f64 + 0.5) / 6.0 + rng.gen_range(-0.015..0.015);
            let y = ys[0] + (ys[1] - ys[0]) * (b as f64 + 0.5) / 3.0 + rng.gen_range(-0.015..0.015);
            out.push([x, y]);
        }
    }
    out
}

/// Whether the polyline enters the cylinder above `hole` through its top face.
pub fn enters_through_top(path: &[P3], hole: [f64; 2]) -> bool {
    let top = TABLE_Z + CYL_H;
    let radial = |p: &P3| ((p[0] - hole[0]).powi(2) + (p[1] - hole[1]).powi(2)).sqrt();
    let inside = |p: &P3| radial(p) <= CYL_R && p[2] >= TABLE_Z - 1e-9 && p[2] <= top;
    for k in 1..path.len() {
        if inside(&path[k]) && !inside(&path[k - 1]) {
            let (a, b) = (path[k - 1], path[k]);
            if a[2] <= top {
                return false; // came in through the side
            }
            let t = (a[2] - top) / (a[2] - b[2]);
            let x = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), top];
            return radial(&x) <= CYL_R;
        }
    }
    false
}

/// The peg's tip below the flange along the tool axis (m): the peg (20 mm diameter, 100 mm
/// long, `services/sim/scenes/ppca_insert.toml`) is held at its top end. The demonstrations
/// and the model are of the tip (the point that goes into the hole); the controller drives the
/// flange, so the model it gets is shifted up by this (exact while the tool axis is vertical,
/// which the hard axis lock keeps within 0.02 rad, i.e. 2 mm at the tip).
pub const PEG_TIP: f64 = 0.10;
/// Perception error of the hole's position given to the controller: uniform in a disc of this
/// radius in the table plane (seeded per target), metres.
pub const PERCEPTION_ERROR_M: f64 = 0.003;

/// The model of the tip shifted to the flange (see [`PEG_TIP`]).
pub fn flange_model(model: &PpcaModel) -> PpcaModel {
    shifted_up(model, PEG_TIP)
}

/// `model` (3-D points) with its mean raised by `dz` along z: a tool tip's model as the model of
/// the frame `dz` above it on a tool pointing straight down.
pub fn shifted_up(model: &PpcaModel, dz: f64) -> PpcaModel {
    let mut m = model.clone();
    let dim = m.dim();
    for p in m.mean_mut().chunks_exact_mut(dim) {
        p[2] += dz;
    }
    m
}

/// One demonstration: its points, each `[x, y, z]`.
pub type Demo = Vec<Vec<f64>>;

/// The seed's 18 targets and `n` demonstrations (each to a hole drawn uniformly in the
/// rectangle), and the random stream after them (the next draws are the same whatever `n`
/// does not change).
pub fn scenario(seed: u64, n: usize) -> (Vec<[f64; 2]>, Vec<Demo>, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let tg = targets(&mut rng);
    let demos = (0..n)
        .map(|_| {
            let hole = [
                rng.gen_range(RECT.0[0]..RECT.0[1]),
                rng.gen_range(RECT.1[0]..RECT.1[1]),
            ];
            demonstration(&mut rng, hole)
        })
        .collect();
    (tg, demos, rng)
}

/// The hole position the controller gets for target `k` of `seed`: the true one plus an error
/// uniform in a disc of [`PERCEPTION_ERROR_M`] (its own random stream, so the targets and the
/// demonstrations do not change with it).
pub fn perceived(seed: u64, k: usize, hole: [f64; 2]) -> [f64; 2] {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9E3C_E97E ^ ((k as u64) << 32));
    let r = PERCEPTION_ERROR_M * rng.gen_range(0.0f64..1.0).sqrt();
    let a = rng.gen_range(0.0..std::f64::consts::TAU);
    [hole[0] + r * a.cos(), hole[1] + r * a.sin()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cylinder_test_tells_top_from_side() {
        let hole = [0.5, 0.3];
        let down = vec![[0.5, 0.3, 0.3], [0.505, 0.3, 0.12], [0.5, 0.3, 0.1]];
        assert!(enters_through_top(&down, hole));
        let side = vec![[0.45, 0.3, 0.12], [0.5, 0.3, 0.11], [0.5, 0.3, 0.1]];
        assert!(!enters_through_top(&side, hole));
        let miss = vec![[0.45, 0.3, 0.3], [0.45, 0.3, 0.1]];
        assert!(!enters_through_top(&miss, hole));
        // Crossing the top disc 3 cm off axis then sliding in: through the side of the disc.
        let off = vec![[0.53, 0.3, 0.2], [0.53, 0.3, 0.15], [0.5, 0.3, 0.14]];
        assert!(!enters_through_top(&off, hole));
    }

    #[test]
    fn a_demonstration_goes_over_the_wall_into_its_hole() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let d = demonstration(&mut rng, [0.55, 0.3]);
        let wall = d
            .iter()
            .filter(|p| p[1].abs() < 0.05)
            .map(|p| p[2])
            .fold(f64::INFINITY, f64::min);
        assert!(wall > 0.32, "lowest over the wall {wall}");
        let path: Vec<P3> = d.iter().map(|p| [p[0], p[1], p[2]]).collect();
        assert!(enters_through_top(&path, [0.55, 0.3]));
    }
}
