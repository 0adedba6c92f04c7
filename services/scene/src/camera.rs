//! Pinhole camera intrinsics and the pixel convention shared by the detector and the renderer.
//!
//! Camera frame: x right, y down, z forward (optical axis), metres. Pixel coordinates are
//! continuous: pixel `(u, v)` (column, row) covers `[u, u+1) x [v, v+1)`, so its centre is at
//! `(u + 0.5, v + 0.5)`. This is the AprilTag C library's convention; the renderer samples pixels
//! over exactly that square.

use crate::error::IntrinsicsError;
use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};

/// Focal lengths and principal point, in pixels. No lens distortion (rectified images).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// Checked constructor: focal lengths positive, everything finite.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self, IntrinsicsError> {
        let k = Self { fx, fy, cx, cy };
        k.validate()?;
        Ok(k)
    }

    pub fn validate(&self) -> Result<(), IntrinsicsError> {
        let Self { fx, fy, cx, cy } = *self;
        let ok = fx > 0.0 && fy > 0.0 && [fx, fy, cx, cy].iter().all(|v| v.is_finite());
        if ok {
            Ok(())
        } else {
            Err(IntrinsicsError { fx, fy, cx, cy })
        }
    }

    /// Project a camera-frame point; `None` if it is not in front of the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if p.z <= 0.0 {
            return None;
        }
        Some(Point2::new(
            self.fx * p.x / p.z + self.cx,
            self.fy * p.y / p.z + self.cy,
        ))
    }

    /// Ray direction (z = 1) through continuous pixel coordinates `(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checked_constructor_and_projection() {
        assert_eq!(
            Intrinsics::new(0.0, 500.0, 320.0, 240.0),
            Err(IntrinsicsError {
                fx: 0.0,
                fy: 500.0,
                cx: 320.0,
                cy: 240.0
            })
        );
        assert!(Intrinsics::new(500.0, 500.0, f64::NAN, 240.0).is_err());
        let k = Intrinsics::new(500.0, 400.0, 320.0, 240.0).unwrap();
        assert_eq!(k.project(&Point3::new(0.1, -0.2, 0.0)), None);
        let q = k.project(&Point3::new(0.1, -0.2, 2.0)).unwrap();
        assert_eq!((q.x, q.y), (345.0, 200.0));
        // The ray through a projected point leads back to it (z = 1).
        let r = k.ray(q.x, q.y);
        assert!((r * 2.0 - nalgebra::Vector3::new(0.1, -0.2, 2.0)).norm() < 1e-12);
    }
}
