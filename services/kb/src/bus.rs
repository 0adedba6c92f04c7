//! The KB service on the bus: decode a request, call [`KbService`], encode the reply (echoing the
//! request id) or an `error_reply_t`. [`KbBus::handle`] works on raw (channel, bytes) so tests and
//! replays drive it without a bus; [`run`] is the binary's loop.

use crate::service::{codes, KbService};
use crate::store::Kind;
use crate::KbError;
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
                    .learn_entry(&m.object_type, &m.mode, m.seed as u64)
                    .and_then(|e| Ok((e.key(), Self::to_json(&e)?)));
                match r {
                    Ok((key, json)) => self.reply(&m.header.request_id, vec![key], vec![json]),
                    Err(e) => self.kb_error(&m.header.request_id, e),
                }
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

/// Serve requests until `shutdown`.
pub fn run(
    lcm: &Lcm,
    kb: &mut KbBus,
    stats: &ServiceStats,
    shutdown: &Shutdown,
) -> Result<(), LcmError> {
    let requests = lcm.subscribe_raw(&request_pattern(), 1000)?;
    stats.set_state(heartbeat_t::STATE_OK, "serving");
    while !shutdown.requested() {
        let m = match requests.recv_timeout(Duration::from_millis(100)) {
            Ok(m) => m,
            Err(RecvError::Timeout) => continue,
            Err(RecvError::Closed) => break,
        };
        stats.count_in();
        let sent = match kb.handle(&m.channel, &m.data) {
            Outcome::Reply(r) => lcm.publish_on(channels::KB_REPLY, &r),
            Outcome::Task(t) => lcm.publish_on(channels::KB_TASK_MODEL, &t),
            Outcome::Error(e) => {
                stats.count_error();
                lcm.publish_on(channels::ERROR_REPLY, &e)
            }
            Outcome::Dropped(why) => {
                stats.count_error();
                log::warn!("kb: dropped undecodable request: {why}");
                continue;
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
    Ok(())
}
