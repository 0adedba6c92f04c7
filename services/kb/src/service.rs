//! The KB service's request handling, independent of the transport: the LCM binary decodes a request
//! message, calls one of these methods and encodes the result (or an error reply with
//! [`KbError::reply_code`]). Every method that changes state returns only after the store has made the
//! change durable.

use crate::learn::learn_entry;
use crate::store::{Kind, Store};
use crate::task::{learn_task, TaskConfig};
use crate::KbError;
use apprentice_contract::clearn::{KbEntry, LearnConfig, TaskModel};
use apprentice_contract::demo::Demonstration;
use apprentice_contract::{ContractError, EffectorMap, SkillModel};

/// Error codes of `apprentice.error_reply_t`.
pub mod codes {
    use apprentice_lcmtypes::apprentice::error_reply_t;
    pub const MALFORMED: i32 = error_reply_t::CODE_MALFORMED;
    pub const INTERNAL: i32 = error_reply_t::CODE_INTERNAL;
    pub const NOT_FOUND: i32 = error_reply_t::CODE_NOT_FOUND;
    pub const REFUSED: i32 = error_reply_t::CODE_REFUSED;
}

impl KbError {
    /// The `error_reply_t` code for a request that failed with this error.
    pub fn reply_code(&self) -> i32 {
        match self {
            KbError::NotFound { .. } => codes::NOT_FOUND,
            KbError::AlreadyExists { .. } => codes::REFUSED,
            KbError::Io { .. }
            | KbError::SchemaVersion { .. }
            | KbError::BadMagic { .. }
            | KbError::Corrupt { .. }
            | KbError::Locked { .. }
            | KbError::ReadOnly { .. } => codes::INTERNAL,
            _ => codes::MALFORMED,
        }
    }
}

#[derive(Debug)]
pub struct KbService {
    store: Store,
    learn: LearnConfig,
    task: TaskConfig,
    /// With a robot: how it realises task roles; a task it cannot perform is refused.
    robot: Option<EffectorMap>,
}

impl KbService {
    pub fn new(store: Store, learn: LearnConfig, task: TaskConfig) -> KbService {
        KbService {
            store,
            learn,
            task,
            robot: None,
        }
    }

    /// Serves task models for the robot of `map`: learning a task whose roles the robot does
    /// not realise fails with `UnmappedRole` (and stores nothing).
    pub fn for_robot(mut self, map: EffectorMap) -> KbService {
        self.robot = Some(map);
        self
    }

    pub fn store(&self) -> &Store {
        &self.store
    }

    /// Validates and stores a demonstration (JSON); returns its id. An id that is stored already
    /// is refused ([`KbError::AlreadyExists`], nothing written): overwrites are explicit, see
    /// [`Self::replace_demo`].
    pub fn submit_demo(&mut self, json: &str) -> Result<String, KbError> {
        self.store_demo(json, false)
    }

    /// [`Self::submit_demo`] that replaces a stored demonstration of the same id.
    pub fn replace_demo(&mut self, json: &str) -> Result<String, KbError> {
        self.store_demo(json, true)
    }

    fn store_demo(&mut self, json: &str, replace: bool) -> Result<String, KbError> {
        let demo = Demonstration::from_json(json)?;
        if replace {
            self.store.put_demo(&demo)?;
        } else {
            self.store.insert_demo(&demo)?;
        }
        Ok(demo.id)
    }

    /// Learns (or re-learns) the entry for (object type, mode) from every stored demo with that label.
    pub fn learn_entry(
        &mut self,
        object_type: &str,
        mode: &str,
        seed: u64,
    ) -> Result<KbEntry, KbError> {
        let mut demos = Vec::new();
        for id in self.store.keys(Kind::Demo) {
            if let Some(d) = self.store.get_demo(&id)? {
                if d.label
                    .as_ref()
                    .is_some_and(|l| l.object_type == object_type && l.mode == mode)
                {
                    demos.push(d);
                }
            }
        }
        if demos.is_empty() {
            return Err(KbError::NotFound {
                kind: "demos labelled".into(),
                key: format!("{object_type}/{mode}"),
            });
        }
        let entry = learn_entry(&demos, &self.learn, &mut crate::seeded_rng(seed))?;
        self.store.put_entry(&entry)?;
        Ok(entry)
    }

    /// Stored entries, optionally only those of one object type.
    pub fn query_entries(&self, object_type: Option<&str>) -> Result<Vec<KbEntry>, KbError> {
        Ok(self
            .store
            .entries()?
            .into_iter()
            .filter(|e| object_type.is_none_or(|t| e.object_type == t))
            .collect())
    }

    /// Learns a task model from stored demo `demo_id` against every stored entry and stores it under
    /// `name` (default: the demo's task name).
    pub fn learn_task(&mut self, demo_id: &str, name: Option<&str>) -> Result<TaskModel, KbError> {
        let demo = self
            .store
            .get_demo(demo_id)?
            .ok_or_else(|| KbError::NotFound {
                kind: "demo".into(),
                key: demo_id.to_string(),
            })?;
        let entries = self.store.entries()?;
        let mut model = learn_task(&demo, &entries, &self.learn, &self.task)?;
        if let Some(n) = name {
            model.name = n.to_string();
        }
        let model = SkillModel::Clearn(model);
        self.check_robot(&model)?;
        self.store.put_task(&model)?;
        model.into_clearn().map_err(KbError::from)
    }

    /// Validates and stores a skill model of any family (the tagged [`SkillModel`] JSON, e.g. a
    /// CC-LfD model from `apprentice cclfd learn`) under its name; returns it. With a robot, a
    /// model it cannot run is refused and nothing is stored (see [`Self::for_robot`]).
    pub fn submit_task(&mut self, json: &str) -> Result<SkillModel, KbError> {
        let model = SkillModel::from_json(json)?;
        if model.name().is_empty() {
            return Err(ContractError::EmptyId {
                what: format!("{} skill model name", model.family()),
            }
            .into());
        }
        self.check_robot(&model)?;
        self.store.put_task(&model)?;
        Ok(model)
    }

    /// With a robot: a C-LEARN task must have an effector for every role (`UnmappedRole`); a
    /// CC-LfD model, whose keyframes are one robot's joint configurations, must be of this robot
    /// (`WrongRobot`).
    fn check_robot(&self, model: &SkillModel) -> Result<(), ContractError> {
        let Some(map) = &self.robot else {
            return Ok(());
        };
        match model {
            SkillModel::Clearn(m) => {
                if let Some(role) = m.roles.iter().find(|r| !map.effectors.contains_key(*r)) {
                    return Err(ContractError::UnmappedRole {
                        robot: map.robot.clone(),
                        role: role.clone(),
                    });
                }
            }
            SkillModel::Cclfd(m) => {
                if m.robot != map.robot {
                    return Err(ContractError::WrongRobot {
                        model: m.name.clone(),
                        model_robot: m.robot.clone(),
                        robot: map.robot.clone(),
                    });
                }
            }
            other => {
                return Err(ContractError::WrongFamily {
                    expected: "clearn or cclfd",
                    found: other.family(),
                })
            }
        }
        Ok(())
    }

    pub fn task_model(&self, name: &str) -> Result<SkillModel, KbError> {
        self.store.get_task(name)?.ok_or_else(|| KbError::NotFound {
            kind: "task".into(),
            key: name.to_string(),
        })
    }

    pub fn list(&self, kind: Kind) -> Vec<String> {
        self.store.keys(kind)
    }

    pub fn delete(&mut self, kind: Kind, key: &str) -> Result<(), KbError> {
        if self.store.delete(kind, key)? {
            Ok(())
        } else {
            Err(KbError::NotFound {
                kind: format!("{kind:?}").to_lowercase(),
                key: key.to_string(),
            })
        }
    }
}
