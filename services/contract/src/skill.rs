//! The skill-model families the product runs, as one tagged union: what `apprentice-kb` stores as a
//! task and serves in `kb_task_model_t.model_json` (`lcmtypes/schemas/skill_model.schema.json`).
//!
//! JSON: the family's model with a `"family"` tag, e.g. `{"family": "clearn", "name": ..., "steps":
//! [...]}`. A model stored before the tag existed (a bare C-LEARN task model) reads as `clearn`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::cclfd::CclfdModel;
use crate::clearn::TaskModel;
use crate::ppca::PpcaModel;
use crate::ContractError;

/// One learned skill, of one of the families.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "family", rename_all = "snake_case")]
#[non_exhaustive]
pub enum SkillModel {
    /// A C-LEARN multi-step task: keyframes with learned geometric constraints, planned per
    /// keyframe pair by trajectory optimisation.
    Clearn(TaskModel),
    /// A CC-LfD keyframe skill: keyframe densities over joint configurations with the conceptual
    /// constraints (predicates) applied at each, sampled by `apprentice-cclfd`.
    Cclfd(CclfdModel),
    /// A PPCA path model `f(s, χ) = W(s) χ + b(s)` (tool positions in the robot's base frame),
    /// learned by `apprentice-ppca`, run by the reactive controller with `χ` as feature variables.
    Ppca(PpcaModel),
}

impl SkillModel {
    /// The family's tag, as in the JSON.
    pub fn family(&self) -> &'static str {
        match self {
            SkillModel::Clearn(_) => "clearn",
            SkillModel::Cclfd(_) => "cclfd",
            SkillModel::Ppca(_) => "ppca",
        }
    }

    pub fn name(&self) -> &str {
        match self {
            SkillModel::Clearn(m) => &m.name,
            SkillModel::Cclfd(m) => &m.name,
            SkillModel::Ppca(m) => &m.name,
        }
    }

    /// Reads a skill model, taking an untagged object as a C-LEARN task model. A PPCA model whose
    /// rows do not hold together (a row of another length than `dim`, a basis function of
    /// another length than the mean) is [`ContractError::InvalidModel`] naming the field.
    pub fn from_value(mut v: serde_json::Value) -> Result<SkillModel, ContractError> {
        if let Some(obj) = v.as_object_mut() {
            if !obj.contains_key("family") {
                obj.insert("family".into(), "clearn".into());
            }
            if obj.get("family").and_then(serde_json::Value::as_str) == Some("ppca") {
                obj.remove("family");
                let rows: crate::ppca::PpcaModelRows =
                    serde_json::from_value(v).map_err(|e| ContractError::Json {
                        what: "skill model".into(),
                        message: e.to_string(),
                    })?;
                let name = rows.name.clone();
                return PpcaModel::try_from(rows)
                    .map(SkillModel::Ppca)
                    .map_err(|message| ContractError::InvalidModel {
                        model: name,
                        message,
                    });
            }
        }
        serde_json::from_value(v).map_err(|e| ContractError::Json {
            what: "skill model".into(),
            message: e.to_string(),
        })
    }

    pub fn from_json(text: &str) -> Result<SkillModel, ContractError> {
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| ContractError::Json {
            what: "skill model".into(),
            message: e.to_string(),
        })?;
        SkillModel::from_value(v)
    }

    /// The C-LEARN task model, or an error naming the family this is.
    pub fn into_clearn(self) -> Result<TaskModel, ContractError> {
        match self {
            SkillModel::Clearn(m) => Ok(m),
            other => Err(ContractError::WrongFamily {
                expected: "clearn",
                found: other.family(),
            }),
        }
    }

    /// The CC-LfD model, or an error naming the family this is.
    pub fn into_cclfd(self) -> Result<CclfdModel, ContractError> {
        match self {
            SkillModel::Cclfd(m) => Ok(m),
            other => Err(ContractError::WrongFamily {
                expected: "cclfd",
                found: other.family(),
            }),
        }
    }

    /// The PPCA model, or an error naming the family this is.
    pub fn into_ppca(self) -> Result<PpcaModel, ContractError> {
        match self {
            SkillModel::Ppca(m) => Ok(m),
            other => Err(ContractError::WrongFamily {
                expected: "ppca",
                found: other.family(),
            }),
        }
    }
}
