use crate::constraints::Role;

/// Errors of the contract: payloads that do not read, or that do not hold together.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ContractError {
    #[error("invalid {what} JSON: {message}")]
    Json { what: String, message: String },
    #[error("{what} has an empty id")]
    EmptyId { what: String },
    #[error("demonstration {demo} has no keyframes")]
    EmptyDemo { demo: String },
    #[error("demonstration {demo} is labelled with no effector roles")]
    NoRoles { demo: String },
    #[error("demonstration {demo}, keyframe {keyframe}: object {object} missing")]
    MissingObject {
        demo: String,
        keyframe: usize,
        object: String,
    },
    #[error("demonstration {demo}, keyframe {keyframe}: effector {role} missing")]
    MissingEffector {
        demo: String,
        keyframe: usize,
        role: Role,
    },
    #[error("cannot resolve frame for step {step}, role {role}: {missing} not available")]
    Unresolved {
        step: usize,
        role: Role,
        missing: String,
    },
    #[error("skill model is of family {found}, expected {expected}")]
    WrongFamily {
        expected: &'static str,
        found: &'static str,
    },
    #[error("robot {robot} has no end effector for role {role}")]
    UnmappedRole { robot: String, role: Role },
    /// A skill model whose data do not hold together (shapes, non-finite values).
    #[error("skill model {model}: {message}")]
    InvalidModel { model: String, message: String },
    /// A skill model learned for one robot (a CC-LfD model's joint configurations are that
    /// robot's) offered to a service of another.
    #[error("skill model {model} is for robot {model_robot}, not {robot}")]
    WrongRobot {
        model: String,
        model_robot: String,
        robot: String,
    },
}
