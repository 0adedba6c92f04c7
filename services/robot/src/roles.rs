//! How a robot realises the roles of skill models (`left`, `right`): which end-effector frame
//! plays each role, and how that frame sits in the canonical hand frame the models are learned in
//! (z = approach, y = finger opening).

use std::collections::BTreeMap;

use apprentice_contract::{EffectorBinding, EffectorMap, Pose};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::Robot;

/// The robot's realisation of the generator's roles (`left`, `right`): the end effector named
/// like the role (or starting with it, e.g. atlas `left_hand`); `hand_to_ee` from the effector's
/// approach (canonical z) and closing (canonical y) axes.
pub fn effector_map(robot: &Robot) -> EffectorMap {
    let mut effectors = BTreeMap::new();
    for role in ["left", "right"] {
        let Some(e) = robot
            .end_effectors
            .iter()
            .find(|e| e.name == role)
            .or_else(|| {
                robot
                    .end_effectors
                    .iter()
                    .find(|e| e.name.starts_with(role))
            })
        else {
            continue;
        };
        let a: Vector3<f64> = e.approach_axis;
        let c: Vector3<f64> = e.closing_axis;
        // Columns: the hand's x, y, z axes in tool-frame coordinates.
        let ee_r_hand = Matrix3::from_columns(&[c.cross(&a), c, a]);
        let hand_r_ee = Rotation3::from_matrix(&ee_r_hand.transpose());
        let frame = robot
            .model
            .frames()
            .get(e.frame.index())
            .map(|f| f.name.clone())
            .unwrap_or_default();
        effectors.insert(
            role.to_string(),
            EffectorBinding {
                frame,
                hand_to_ee: Pose::from_parts(
                    Vector3::zeros(),
                    UnitQuaternion::from_rotation_matrix(&hand_r_ee),
                ),
            },
        );
    }
    EffectorMap {
        robot: robot.name.clone(),
        effectors,
    }
}
