//! The KB service on the bus: decode a request, call [`KbService`], encode the reply (echoing the
//! request id) or an `error_reply_t`. [`KbBus::handle`] works on raw (channel, bytes) so tests and
//! replays drive it without a bus; [`run`] is the binary's loop.

use crate::service::{codes, KbService, LearnJob};
use crate::store::Kind;
use crate::KbError;
use apprentice_contract::clearn::KbEntry;
use apprentice_contract::SkillModel;
use apprentice_lcm::{Lcm, LcmError, Message, RecvError};
use apprentice_lcmtypes::apprentice::{
    error_reply_t, heartbeat_t, kb_delete_t, kb_demo_t, kb_fetch_task_t, kb_learn_entry_t,
    kb_learn_task_t, kb_query_t, kb_reply_t, kb_submit_task_t, kb_task_model_t,
};
use apprentice_lcmtypes::channels;
use apprentice_service::{error_reply, Clock, ServiceStats, Shutdown};
use std::sync::Arc;
use std::time::Duration;

/// What a request produces.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Reply(kb_reply_t),
    Task(kb_task_model_t),
    Error(error_reply_t),
    /// Undecodable bytes: no request id to answer to (counted and logged).
    Dropped(String),
}

/// Every request channel, as one anchored pattern.
pub fn request_pattern() -> String {
    [
        channels::KB_DEMO.name(),
        channels::KB_LEARN_ENTRY.name(),
        channels::KB_QUERY.name(),
        channels::KB_TASK_LEARN.name(),
        channels::KB_TASK_FETCH.name(),
        channels::KB_DELETE.name(),
        channels::KB_TASK_SUBMIT.name(),
    ]
    .join("|")
}

pub struct KbBus {
    svc: KbService,
    clock: Arc<dyn Clock>,
}

fn kind_of(k: i8) -> Option<Kind> {
    match k {
        kb_query_t::KIND_DEMO => Some(Kind::Demo),
        kb_query_t::KIND_ENTRY => Some(Kind::Entry),
        kb_query_t::KIND_TASK => Some(Kind::Task),
        _ => None,
    }
}

impl KbBus {
    pub fn new(svc: KbService, clock: Arc<dyn Clock>) -> KbBus {
        KbBus { svc, clock }
    }

    pub fn service(&self) -> &KbService {
        &self.svc
    }

    fn reply(&self, request_id: &str, keys: Vec<String>, items: Vec<String>) -> Outcome {
        Outcome::Reply(kb_reply_t {
            utime: self.clock.now_utime(),
            request_id: request_id.to_string(),
            nkeys: keys.len() as i32,
            keys,
            nitems: items.len() as i32,
            items_json: items,
        })
    }

    fn error(&self, request_id: &str, code: i32, message: String) -> Outcome {
        Outcome::Error(error_reply(&*self.clock, request_id, "kb", code, message))
    }

    fn kb_error(&self, request_id: &str, e: KbError) -> Outcome {
        self.error(request_id, e.reply_code(), e.to_string())
    }

    fn to_json<T: serde::Serialize>(v: &T) -> Result<String, KbError> {
        serde_json::to_string(v).map_err(|e| KbError::Json {
            what: "reply".into(),
            message: e.to_string(),
        })
    }

    /// Handle one request message.
    pub fn handle(&mut self, channel: &str, data: &[u8]) -> Outcome {
        macro_rules! decode {
            ($t:ty) => {
                match <$t>::decode(data) {
                    Ok(m) => m,
                    Err(e) => return Outcome::Dropped(format!("{channel}: {e}")),
                }
            };
        }
        match channel {
            c if c == channels::KB_DEMO.name() => {
                let m = decode!(kb_demo_t);
                match self.svc.submit_demo(&m.demo_json) {
                    Ok(id) => self.reply(&m.header.request_id, vec![id], vec![]),
                    Err(e) => self.kb_error(&m.header.request_id, e),
                }
            }
            c if c == channels::KB_LEARN_ENTRY.name() => {
                let m = decode!(kb_learn_entry_t);
                let r = self
                    .svc
                    .learn_job(&m.object_type, &m.mode, m.seed as u64)
                    .and_then(|job| job.run());
                self.learned(&m.header.request_id, r)
            }
            c if c == channels::KB_QUERY.name() => {
                let m = decode!(kb_query_t);
                let Some(kind) = kind_of(m.kind) else {
                    return self.error(
                        &m.header.request_id,
                        codes::MALFORMED,
                        format!("unknown kind {}", m.kind),
                    );
                };
                let filter = (!m.filter.is_empty()).then_some(m.filter.as_str());
                let r: Result<(Vec<String>, Vec<String>), KbError> = match kind {
                    Kind::Entry => self.svc.query_entries(filter).and_then(|es| {
                        let keys = es.iter().map(|e| e.key()).collect();
                        let items = es.iter().map(Self::to_json).collect::<Result<_, _>>()?;
                        Ok((keys, items))
                    }),
                    Kind::Task => match filter {
                        Some(name) => self.svc.task_model(name).and_then(|t| {
                            Ok((vec![t.name().to_string()], vec![Self::to_json(&t)?]))
                        }),
                        None => Ok((self.svc.list(Kind::Task), vec![])),
                    },
                    Kind::Demo => Ok((
                        self.svc
                            .list(Kind::Demo)
                            .into_iter()
                            .filter(|k| filter.is_none_or(|f| k == f))
                            .collect(),
                        vec![],
                    )),
                };
                match r {
                    Ok((keys, items)) => self.reply(&m.header.request_id, keys, items),
                    Err(e) => self.kb_error(&m.header.request_id, e),
                }
            }
            c if c == channels::KB_TASK_LEARN.name() => {
                let m = decode!(kb_learn_task_t);
                let name = (!m.task_name.is_empty()).then_some(m.task_name.as_str());
                let r = self
                    .svc
                    .learn_task(&m.demo_id, name)
                    .map(SkillModel::Clearn)
                    .and_then(|t| Ok((t.name().to_string(), Self::to_json(&t)?)));
                self.task_outcome(&m.header.request_id, r)
            }
            c if c == channels::KB_TASK_FETCH.name() => {
                let m = decode!(kb_fetch_task_t);
                let r = self
                    .svc
                    .task_model(&m.task_name)
                    .and_then(|t| Ok((t.name().to_string(), Self::to_json(&t)?)));
                self.task_outcome(&m.header.request_id, r)
            }
            c if c == channels::KB_TASK_SUBMIT.name() => {
                let m = decode!(kb_submit_task_t);
                let r = self
                    .svc
                    .submit_task(&m.model_json)
                    .and_then(|t| Ok((t.name().to_string(), Self::to_json(&t)?)));
                self.task_outcome(&m.header.request_id, r)
            }
            c if c == channels::KB_DELETE.name() => {
                let m = decode!(kb_delete_t);
                let Some(kind) = kind_of(m.kind) else {
                    return self.error(
                        &m.header.request_id,
                        codes::MALFORMED,
                        format!("unknown kind {}", m.kind),
                    );
                };
                match self.svc.delete(kind, &m.key) {
                    Ok(()) => self.reply(&m.header.request_id, vec![m.key.clone()], vec![]),
                    Err(e) => self.kb_error(&m.header.request_id, e),
                }
            }
            other => Outcome::Dropped(format!("not a KB request channel: {other}")),
        }
    }

    /// Stores a learned entry and answers `request_id` with it (or with the learn's error).
    pub fn learned(&mut self, request_id: &str, r: Result<KbEntry, KbError>) -> Outcome {
        let r = r.and_then(|e| {
            self.svc.store_entry(&e)?;
            Ok((e.key(), Self::to_json(&e)?))
        });
        match r {
            Ok((key, json)) => self.reply(request_id, vec![key], vec![json]),
            Err(e) => self.kb_error(request_id, e),
        }
    }

    /// A KB_LEARN_ENTRY request as a job for the worker, or the outcome to answer at once
    /// (undecodable, no such demos, too many keyframes).
    fn learn_request(&self, data: &[u8]) -> Result<(String, LearnJob), Outcome> {
        let m = kb_learn_entry_t::decode(data)
            .map_err(|e| Outcome::Dropped(format!("{}: {e}", channels::KB_LEARN_ENTRY.name())))?;
        self.svc
            .learn_job(&m.object_type, &m.mode, m.seed as u64)
            .map(|job| (m.header.request_id.clone(), job))
            .map_err(|e| self.kb_error(&m.header.request_id, e))
    }

    fn task_outcome(&self, request_id: &str, r: Result<(String, String), KbError>) -> Outcome {
        match r {
            Ok((name, model_json)) => Outcome::Task(kb_task_model_t {
                utime: self.clock.now_utime(),
                request_id: request_id.to_string(),
                name,
                model_json,
            }),
            Err(e) => self.kb_error(request_id, e),
        }
    }
}

/// Learns waiting behind the running one, at most (the bus loop answers BUSY beyond).
pub const LEARN_QUEUE: usize = 4;

fn publish(lcm: &Lcm, stats: &ServiceStats, outcome: Outcome) {
    let sent = match outcome {
        Outcome::Reply(r) => lcm.publish_on(channels::KB_REPLY, &r),
        Outcome::Task(t) => lcm.publish_on(channels::KB_TASK_MODEL, &t),
        Outcome::Error(e) => {
            stats.count_error();
            lcm.publish_on(channels::ERROR_REPLY, &e)
        }
        Outcome::Dropped(why) => {
            stats.count_error();
            log::warn!("kb: dropped undecodable request: {why}");
            return;
        }
    };
    match sent {
        Ok(()) => stats.count_out(),
        Err(e) => {
            stats.count_error();
            log::warn!("kb: reply not sent: {e}");
        }
    }
}

/// The heartbeat detail: what the worker learns and how many learns wait.
fn busy_detail(learning: &std::collections::VecDeque<String>) -> String {
    match learning.front() {
        None => "serving".to_string(),
        Some(now) => format!(
            "busy learning {now} ({} queued); serving queries",
            learning.len() - 1
        ),
    }
}

/// Serve requests until `shutdown`, with at most [`LEARN_QUEUE`] learns waiting.
pub fn run(
    lcm: &Lcm,
    kb: &mut KbBus,
    stats: &ServiceStats,
    shutdown: &Shutdown,
) -> Result<(), LcmError> {
    run_with_queue(lcm, kb, stats, shutdown, LEARN_QUEUE)
}

/// Serve requests until `shutdown`. Learning (KB_LEARN_ENTRY, whose time grows with the square
/// of the keyframe count) runs on a worker thread, one learn at a time: the loop answers every
/// other request meanwhile, and the heartbeat says "busy learning OBJECT/MODE (N queued)". The
/// demos are read from the store when the request arrives and the entry is stored (durably)
/// when the learn finishes, both on this thread, so the store has one user. Learns beyond
/// `queue` waiting behind the running one are answered BUSY (error_reply_t CODE_BUSY).
pub fn run_with_queue(
    lcm: &Lcm,
    kb: &mut KbBus,
    stats: &ServiceStats,
    shutdown: &Shutdown,
    queue: usize,
) -> Result<(), LcmError> {
    let requests = lcm.subscribe_raw(&request_pattern(), 1000)?;
    let (jobs, job_rx) = std::sync::mpsc::sync_channel::<(String, LearnJob)>(queue);
    let (done_tx, done) = std::sync::mpsc::channel::<(String, Result<KbEntry, KbError>)>();
    // (it ends when this loop drops `jobs`, after the learn it runs, if any)
    std::thread::spawn(move || {
        while let Ok((request_id, job)) = job_rx.recv() {
            let r = job.run();
            if done_tx.send((request_id, r)).is_err() {
                break;
            }
        }
    });
    // The learn running, then those waiting, by name.
    let mut learning = std::collections::VecDeque::new();
    stats.set_state(heartbeat_t::STATE_OK, "serving");
    while !shutdown.requested() {
        while let Ok((request_id, r)) = done.try_recv() {
            learning.pop_front();
            stats.set_state(heartbeat_t::STATE_OK, busy_detail(&learning));
            let outcome = kb.learned(&request_id, r);
            publish(lcm, stats, outcome);
        }
        let m = match requests.recv_timeout(Duration::from_millis(if learning.is_empty() {
            100
        } else {
            10
        })) {
            Ok(m) => m,
            Err(RecvError::Timeout) => continue,
            Err(RecvError::Closed) => break,
        };
        stats.count_in();
        if m.channel == channels::KB_LEARN_ENTRY.name() {
            match kb.learn_request(&m.data) {
                Ok((request_id, job)) => {
                    let name = job.name();
                    match jobs.try_send((request_id.clone(), job)) {
                        Ok(()) => {
                            learning.push_back(name);
                            stats.set_state(heartbeat_t::STATE_OK, busy_detail(&learning));
                        }
                        Err(_) => {
                            let busy = KbError::Busy {
                                learning: learning.front().cloned().unwrap_or_default(),
                                queued: learning.len().saturating_sub(1),
                                capacity: queue,
                            };
                            publish(lcm, stats, kb.kb_error(&request_id, busy));
                        }
                    }
                }
                Err(outcome) => publish(lcm, stats, outcome),
            }
            continue;
        }
        let outcome = kb.handle(&m.channel, &m.data);
        publish(lcm, stats, outcome);
    }
    Ok(())
}
