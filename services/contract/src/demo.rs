//! Keyframe demonstrations: the data an operator records.
//!
//! A [`Demonstration`] is a sequence of [`Keyframe`]s; each keyframe records, for every end effector
//! (by role), its world pose and gripper state, and the world pose of every object in the scene.
//! Reaching/grasping demonstrations carry a [`DemoLabel`] (object type, mode). The JSON form is the
//! serde form of these structs (`lcmtypes/schemas/demonstration.schema.json`, carried in
//! `kb_demo_t.demo_json`).

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::constraints::{Gripper, Role};
use crate::pose::Pose;
use crate::ContractError;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EffectorState {
    /// End-effector (canonical hand frame: z = approach, y = finger opening) pose in the world.
    pub pose: Pose,
    pub gripper: Gripper,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectState {
    pub object_type: String,
    /// Object frame in the world.
    pub pose: Pose,
    /// Rotational symmetry axis in the object frame (a cylinder's z), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symmetry_axis: Option<[f64; 3]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Keyframe {
    /// Microseconds; supplied by the recorder's clock.
    pub utime: i64,
    pub effectors: BTreeMap<Role, EffectorState>,
    /// Scene objects by instance name.
    pub objects: BTreeMap<String, ObjectState>,
}

/// (object type, mode), e.g. ("cylinder", "side-grasp").
#[derive(
    Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema,
)]
#[serde(deny_unknown_fields)]
pub struct DemoLabel {
    pub object_type: String,
    pub mode: String,
    /// Instance name of the object in the keyframes' `objects`.
    pub object: String,
    /// The effectors that take part, in the order their features are concatenated.
    pub roles: Vec<Role>,
}

impl DemoLabel {
    /// Store key `object_type/mode`.
    pub fn key(&self) -> String {
        format!("{}/{}", self.object_type, self.mode)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Demonstration {
    pub id: String,
    /// Set for reaching/grasping demonstrations that teach a KB entry.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<DemoLabel>,
    /// Set for multi-step task demonstrations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<String>,
    pub keyframes: Vec<Keyframe>,
}

impl Demonstration {
    /// Checks that the demo is usable: a non-blank id, keyframes present, and for a labelled demo
    /// every keyframe holds the labelled object and effectors. (Orientations are checked when
    /// read: [`crate::pose::Quat`] refuses a quaternion whose norm is not 1 within 0.001.)
    pub fn validate(&self) -> Result<(), ContractError> {
        if self.id.trim().is_empty() {
            return Err(ContractError::EmptyId {
                what: "demonstration".into(),
            });
        }
        if self.keyframes.is_empty() {
            return Err(ContractError::EmptyDemo {
                demo: self.id.clone(),
            });
        }
        if let Some(label) = &self.label {
            if label.roles.is_empty() {
                return Err(ContractError::NoRoles {
                    demo: self.id.clone(),
                });
            }
            for (index, kf) in self.keyframes.iter().enumerate() {
                if !kf.objects.contains_key(&label.object) {
                    return Err(ContractError::MissingObject {
                        demo: self.id.clone(),
                        keyframe: index,
                        object: label.object.clone(),
                    });
                }
                for role in &label.roles {
                    if !kf.effectors.contains_key(role) {
                        return Err(ContractError::MissingEffector {
                            demo: self.id.clone(),
                            keyframe: index,
                            role: role.clone(),
                        });
                    }
                }
            }
        }
        Ok(())
    }

    pub fn from_json(text: &str) -> Result<Demonstration, ContractError> {
        let demo: Demonstration = serde_json::from_str(text).map_err(|e| ContractError::Json {
            what: "demonstration".into(),
            message: e.to_string(),
        })?;
        demo.validate()?;
        Ok(demo)
    }

    pub fn to_json(&self) -> Result<String, ContractError> {
        serde_json::to_string_pretty(self).map_err(|e| ContractError::Json {
            what: "demonstration".into(),
            message: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kf() -> Keyframe {
        let mut effectors = BTreeMap::new();
        effectors.insert(
            "right".to_string(),
            EffectorState {
                pose: Pose::IDENTITY,
                gripper: Gripper::Open,
            },
        );
        let mut objects = BTreeMap::new();
        objects.insert(
            "cyl".to_string(),
            ObjectState {
                object_type: "cylinder".into(),
                pose: Pose::IDENTITY,
                symmetry_axis: Some([0.0, 0.0, 1.0]),
            },
        );
        Keyframe {
            utime: 5,
            effectors,
            objects,
        }
    }

    #[test]
    fn json_round_trip_and_validation() {
        let demo = Demonstration {
            id: "d0".into(),
            label: Some(DemoLabel {
                object_type: "cylinder".into(),
                mode: "side-grasp".into(),
                object: "cyl".into(),
                roles: vec!["right".into()],
            }),
            task: None,
            keyframes: vec![kf(), kf()],
        };
        let text = demo.to_json().unwrap();
        assert_eq!(Demonstration::from_json(&text).unwrap(), demo);

        let mut bad = demo.clone();
        if let Some(l) = bad.label.as_mut() {
            l.roles = vec!["left".into()];
        }
        let err = Demonstration::from_json(&bad.to_json().unwrap()).unwrap_err();
        assert!(
            matches!(err, ContractError::MissingEffector { keyframe: 0, ref role, .. } if role == "left")
        );

        for id in ["", " \t"] {
            let mut blank = demo.clone();
            blank.id = id.into();
            assert_eq!(
                Demonstration::from_json(&blank.to_json().unwrap()),
                Err(ContractError::EmptyId {
                    what: "demonstration".into()
                })
            );
        }

        let unknown = text.replacen("\"utime\"", "\"bogus\": 1, \"utime\"", 1);
        assert!(matches!(
            Demonstration::from_json(&unknown),
            Err(ContractError::Json { .. })
        ));
    }
}
