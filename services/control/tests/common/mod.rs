//! The demonstrations the PPCA tests learn from (shared by tests/ppca.rs and tests/ppca_qp.rs).
#![allow(dead_code)]

use apprentice_robot::nalgebra::Vector3;

/// Control period of the PPCA tests (200 Hz).
pub const DT: f64 = 0.005;

/// Five arcs from the tool's start over a 12-18 cm obstacle to ends spread ±4 cm.
pub fn arcs(p0: Vector3<f64>) -> Vec<Vec<Vec<f64>>> {
    [
        (0.0, 0.0, 0.15),
        (0.04, 0.02, 0.12),
        (-0.04, 0.03, 0.18),
        (0.02, -0.04, 0.14),
        (-0.03, -0.02, 0.16),
    ]
    .iter()
    .map(|(dx, dy, h)| {
        (0..120)
            .map(|i| {
                let s = i as f64 / 119.0;
                let end = p0 + Vector3::new(0.1 + dx, 0.25 + dy, -0.05);
                let p = p0
                    + (end - p0) * s
                    + Vector3::new(0.0, 0.0, h * (std::f64::consts::PI * s).sin());
                vec![p.x, p.y, p.z]
            })
            .collect()
    })
    .collect()
}

/// The model of the five arcs with four basis functions.
pub fn arcs_model(p0: Vector3<f64>) -> apprentice_contract::PpcaModel {
    apprentice_ppca::learn(
        "arcs",
        &arcs(p0),
        &apprentice_ppca::LearnConfig {
            components: apprentice_ppca::Components::Fixed(4),
            ..Default::default()
        },
    )
    .unwrap()
}
