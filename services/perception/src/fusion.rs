//! Object pose from several tags: Gauss-Newton on the pixel reprojection error of every corner of
//! every tag seen on the object, started from the best single-tag pose.

use apprentice_scene::Intrinsics;
use nalgebra::{
    Isometry3, Matrix6, Point2, Point3, Translation3, UnitQuaternion, Vector3, Vector6,
};

/// One 3-D point (object frame) and where it was seen (pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    pub object: Point3<f64>,
    pub pixel: Point2<f64>,
}

/// Result of a refinement.
#[derive(Debug, Clone, PartialEq)]
pub struct Refined {
    pub camera_from_object: Isometry3<f64>,
    /// RMS pixel residual at the solution.
    pub rms_px: f64,
    pub iterations: usize,
}

fn rms(pose: &Isometry3<f64>, pts: &[Correspondence], k: &Intrinsics) -> f64 {
    let mut sum = 0.0;
    for c in pts {
        match k.project(&(pose * c.object)) {
            Some(q) => sum += (q - c.pixel).norm_squared(),
            None => return f64::INFINITY,
        }
    }
    (sum / pts.len().max(1) as f64).sqrt()
}

/// Minimise the pixel reprojection error over the camera-from-object pose (Levenberg-Marquardt
/// on a left perturbation `exp([w, v]) * T`). Returns the start pose unchanged if no step helps.
pub fn refine_pose(
    start: Isometry3<f64>,
    pts: &[Correspondence],
    k: &Intrinsics,
    max_iterations: usize,
) -> Refined {
    let mut pose = start;
    let mut cost = rms(&pose, pts, k);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for _ in 0..max_iterations {
        iterations += 1;
        let mut jtj = Matrix6::<f64>::zeros();
        let mut jtr = Vector6::<f64>::zeros();
        for c in pts {
            let y = pose * c.object;
            if y.z <= 0.0 {
                continue;
            }
            let iz = 1.0 / y.z;
            let u = k.fx * y.x * iz + k.cx;
            let v = k.fy * y.y * iz + k.cy;
            let r = [u - c.pixel.x, v - c.pixel.y];
            // d(u,v)/dY
            let du = Vector3::new(k.fx * iz, 0.0, -k.fx * y.x * iz * iz);
            let dv = Vector3::new(0.0, k.fy * iz, -k.fy * y.y * iz * iz);
            // dY/d[w, v] = [-[Y]x, I]  =>  row = [ (Y x g)^T, g^T ] for gradient g.
            for (g, res) in [(du, r[0]), (dv, r[1])] {
                let yw = y.coords.cross(&g);
                let row = Vector6::new(yw.x, yw.y, yw.z, g.x, g.y, g.z);
                jtj += row * row.transpose();
                jtr += row * res;
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj;
            for i in 0..6 {
                a[(i, i)] += lambda * (1.0 + jtj[(i, i)]);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = -chol.solve(&jtr);
            let w = Vector3::new(step[0], step[1], step[2]);
            let t = Vector3::new(step[3], step[4], step[5]);
            let delta =
                Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(w));
            let candidate = delta * pose;
            let c = rms(&candidate, pts, k);
            if c < cost {
                let gain = cost - c;
                pose = candidate;
                cost = c;
                lambda = (lambda * 0.3).max(1e-9);
                improved = gain > 1e-12 * cost.max(1e-12);
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    Refined {
        camera_from_object: pose,
        rms_px: cost,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_perturbed_pose_exactly() {
        let k = Intrinsics::new(900.0, 900.0, 640.0, 360.0).unwrap();
        let truth = Isometry3::from_parts(
            Translation3::new(0.1, -0.05, 0.8),
            UnitQuaternion::from_euler_angles(0.4, -0.3, 0.2),
        );
        let pts: Vec<Correspondence> = [
            (-0.05, -0.05, 0.0),
            (0.05, -0.05, 0.0),
            (0.05, 0.05, 0.0),
            (-0.05, 0.05, 0.0),
            (0.1, 0.0, 0.07),
            (0.1, 0.04, 0.03),
        ]
        .iter()
        .map(|&(x, y, z)| {
            let object = Point3::new(x, y, z);
            Correspondence {
                object,
                pixel: k.project(&(truth * object)).unwrap(),
            }
        })
        .collect();
        let start = Isometry3::from_parts(
            Translation3::new(0.11, -0.04, 0.85),
            UnitQuaternion::from_euler_angles(0.45, -0.25, 0.22),
        );
        let r = refine_pose(start, &pts, &k, 50);
        assert!(r.rms_px < 1e-6, "rms {}", r.rms_px);
        let dt = (r.camera_from_object.translation.vector - truth.translation.vector).norm();
        assert!(dt < 1e-8, "dt {dt}");
        assert!(r.camera_from_object.rotation.angle_to(&truth.rotation) < 1e-8);
    }
}
