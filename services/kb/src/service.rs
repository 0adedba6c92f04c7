//! The KB service's request handling, independent of the transport: the LCM binary decodes a request
//! message, calls one of these methods and encodes the result (or an error reply with
//! [`KbError::reply_code`]). Every method that changes state returns only after the store has made the
//! change durable.

use crate::learn::learn_entry_within;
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
    pub const BUSY: i32 = error_reply_t::CODE_BUSY;
    pub const TIMEOUT: i32 = error_reply_t::CODE_TIMEOUT;
}

/// The most work one learn may do, as keyframes x clusters (all keyframes of the demos of one
/// (object type, mode) x their mean count per demo, the k of k-means). Measured in a debug
/// build: 7 demos x 2 keyframes (the experiments' entries: 14 x 2 = 28) learn in milliseconds,
/// 7 x 9 (567) in 35 ms, 1 x 64 (4096) in 1.4 s, 1 x 100 (10000) in 5.6 s, 1 x 200 (40000) in
/// 44 s: growing faster than the product, so the bound is on it. 8192 leaves room for hundreds
/// of ordinary demos and refuses the pathological ones (a 658 kB demo blocked the KB for 48 s)
/// before any work.
pub const MAX_LEARN_WORK: usize = 8192;

/// The longest one learn may run before it stops with [`KbError::OverBudget`] (TIMEOUT),
/// `apprentice-kb --learn-budget-s`. The work bound above keeps ordinary learns far inside it
/// (the largest allowed, 8192, took about 3 s in a debug build); the budget is the second fence,
/// for a slow machine or a learn whose k-means converges slowly: the worker is freed for the
/// next learn, and nothing is stored.
pub const DEFAULT_LEARN_BUDGET: std::time::Duration = std::time::Duration::from_secs(30);

impl KbError {
    /// The `error_reply_t` code for a request that failed with this error.
    pub fn reply_code(&self) -> i32 {
        match self {
            KbError::NotFound { .. } => codes::NOT_FOUND,
            KbError::AlreadyExists { .. } | KbError::TooManyKeyframes { .. } => codes::REFUSED,
            KbError::Busy { .. } => codes::BUSY,
            KbError::OverBudget { .. } => codes::TIMEOUT,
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
    /// The most work (keyframes x clusters) one learn does ([`MAX_LEARN_WORK`]).
    max_work: usize,
    /// How long one learn may run ([`DEFAULT_LEARN_BUDGET`]; `None`: no limit).
    budget: Option<std::time::Duration>,
}

/// What learning one entry needs, gathered from the store: the part of a learn that runs on the
/// bus loop's worker thread ([`LearnJob::run`]) without the store.
#[derive(Debug, Clone)]
pub struct LearnJob {
    pub object_type: String,
    pub mode: String,
    pub seed: u64,
    demos: Vec<Demonstration>,
    learn: LearnConfig,
    budget: Option<std::time::Duration>,
}

impl LearnJob {
    /// "object_type/mode", as errors and the heartbeat name it.
    pub fn name(&self) -> String {
        format!("{}/{}", self.object_type, self.mode)
    }

    /// The learning itself (CPU only), within the service's time budget, counted from when it
    /// starts (not from when it was queued).
    pub fn run(&self) -> Result<KbEntry, KbError> {
        learn_entry_within(
            &self.demos,
            &self.learn,
            &mut crate::seeded_rng(self.seed),
            self.budget,
        )
    }
}

/// A request field that names something must not be empty or blank.
fn named(value: &str, what: &str) -> Result<(), KbError> {
    if value.trim().is_empty() {
        return Err(ContractError::EmptyId { what: what.into() }.into());
    }
    Ok(())
}

impl KbService {
    pub fn new(store: Store, learn: LearnConfig, task: TaskConfig) -> KbService {
        KbService {
            store,
            learn,
            task,
            robot: None,
            max_work: MAX_LEARN_WORK,
            budget: Some(DEFAULT_LEARN_BUDGET),
        }
    }

    /// Bounds how long one learn runs (default [`DEFAULT_LEARN_BUDGET`]; `None`: no limit).
    pub fn with_learn_budget(mut self, budget: Option<std::time::Duration>) -> KbService {
        self.budget = budget;
        self
    }

    /// Bounds one learn to `max` keyframes x clusters (default [`MAX_LEARN_WORK`]).
    pub fn with_max_learn_work(mut self, max: usize) -> KbService {
        self.max_work = max;
        self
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
        let job = self.learn_job(object_type, mode, seed)?;
        let entry = job.run()?;
        self.store_entry(&entry)?;
        Ok(entry)
    }

    /// Stores a learned entry (durably, as every change).
    pub fn store_entry(&mut self, entry: &KbEntry) -> Result<(), KbError> {
        self.store.put_entry(entry).map(|_| ())
    }

    /// Gathers the demos for (object type, mode) and checks the keyframe bound: the job to run
    /// (anywhere), whose entry [`Self::store_entry`] then stores.
    pub fn learn_job(&self, object_type: &str, mode: &str, seed: u64) -> Result<LearnJob, KbError> {
        named(object_type, "learn request's object type")?;
        named(mode, "learn request's mode")?;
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
        let keyframes: usize = demos.iter().map(|d| d.keyframes.len()).sum();
        // (as the learner picks k: the rounded mean keyframe count)
        let clusters = (keyframes as f64 / demos.len() as f64).round() as usize;
        let work = keyframes.saturating_mul(clusters);
        if work > self.max_work {
            return Err(KbError::TooManyKeyframes {
                entry: format!("{object_type}/{mode}"),
                keyframes,
                demos: demos.len(),
                clusters,
                work,
                limit: self.max_work,
            });
        }
        Ok(LearnJob {
            object_type: object_type.to_string(),
            mode: mode.to_string(),
            seed,
            demos,
            learn: self.learn.clone(),
            budget: self.budget,
        })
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
        named(demo_id, "task learn request's demo")?;
        if let Some(n) = name {
            named(n, "task learn request's task name")?;
        }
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
        if let SkillModel::Ppca(m) = &model {
            m.validate()
                .map_err(|message| ContractError::InvalidModel {
                    model: m.name.clone(),
                    message,
                })?;
        }
        self.check_robot(&model)?;
        self.store.put_task(&model)?;
        Ok(model)
    }

    /// With a robot: a C-LEARN task must have an effector for every role (`UnmappedRole`); a
    /// CC-LfD model, whose keyframes are one robot's joint configurations, must be of this robot
    /// (`WrongRobot`); a PPCA model (tool positions in the base frame) is accepted.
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
            // Tool positions in the base frame: any robot with an effector runs it.
            SkillModel::Ppca(_) => {}
            other => {
                return Err(ContractError::WrongFamily {
                    expected: "clearn, cclfd or ppca",
                    found: other.family(),
                })
            }
        }
        Ok(())
    }

    pub fn task_model(&self, name: &str) -> Result<SkillModel, KbError> {
        named(name, "task fetch request's task name")?;
        self.store.get_task(name)?.ok_or_else(|| KbError::NotFound {
            kind: "task".into(),
            key: name.to_string(),
        })
    }

    pub fn list(&self, kind: Kind) -> Vec<String> {
        self.store.keys(kind)
    }

    pub fn delete(&mut self, kind: Kind, key: &str) -> Result<(), KbError> {
        named(key, "delete request's key")?;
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
