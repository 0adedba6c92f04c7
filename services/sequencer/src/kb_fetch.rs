//! `--kb`: the task model fetched from the running `apprentice-kb` over the bus (KB_TASK_FETCH,
//! answered on KB_TASK_MODEL or ERROR_REPLY with the same request id).
//!
//! The KB may start after the sequencer (`apprentice up` starts them together), so an unanswered
//! fetch is sent again every `resend` until `timeout`; a refusal (the KB has no such task, or
//! it is not a C-LEARN model) ends the wait at once with the KB's message.

use apprentice_contract::{SkillModel, TaskModel};
use apprentice_lcm::{Lcm, RecvError};
use apprentice_lcmtypes::apprentice::kb_fetch_task_t;
use apprentice_lcmtypes::channels;
use apprentice_service::{operator, Clock, RequestIds};
use std::time::{Duration, Instant};

#[derive(Debug, thiserror::Error)]
pub enum KbFetchError {
    #[error("the KB refused task '{task}' (request {request_id}, code {code}): {message}")]
    Refused {
        task: String,
        request_id: String,
        code: i32,
        message: String,
    },
    #[error("no answer from apprentice-kb for task '{task}' within {secs:.0} s: is it running on this bus?")]
    NoAnswer { task: String, secs: f64 },
    #[error("the KB's model '{task}' does not parse: {message}")]
    BadModel { task: String, message: String },
    #[error("the KB's model '{task}' is a {family} model, not a C-LEARN task")]
    NotClearn { task: String, family: String },
    #[error("bus: {0}")]
    Bus(String),
}

/// Fetch C-LEARN task model `task` from the KB on `lcm`.
pub fn fetch_task_model(
    lcm: &Lcm,
    task: &str,
    sender: &str,
    clock: &dyn Clock,
    timeout: Duration,
    resend: Duration,
) -> Result<TaskModel, KbFetchError> {
    let model = fetch_skill_model(lcm, task, sender, clock, timeout, resend)?;
    let family = model.family().to_string();
    model.into_clearn().map_err(|_| KbFetchError::NotClearn {
        task: task.into(),
        family,
    })
}

/// Fetch skill model `task` of any family from the KB on `lcm` (`apprentice ppca plan
/// --kb-entry` takes a `ppca` one).
pub fn fetch_skill_model(
    lcm: &Lcm,
    task: &str,
    sender: &str,
    clock: &dyn Clock,
    timeout: Duration,
    resend: Duration,
) -> Result<SkillModel, KbFetchError> {
    let bus = |e: apprentice_lcm::LcmError| KbFetchError::Bus(e.to_string());
    let models = lcm.subscribe_on(channels::KB_TASK_MODEL, 16).map_err(bus)?;
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 64).map_err(bus)?;
    let ids = RequestIds::new(sender);
    let mut sent: Vec<String> = Vec::new();
    let deadline = Instant::now() + timeout;
    let mut next_send = Instant::now();
    while Instant::now() < deadline {
        if Instant::now() >= next_send {
            let header = operator::header(clock, &ids, sender, resend);
            sent.push(header.request_id.clone());
            lcm.publish_on(
                channels::KB_TASK_FETCH,
                &kb_fetch_task_t {
                    header,
                    task_name: task.into(),
                },
            )
            .map_err(bus)?;
            next_send = Instant::now() + resend;
        }
        match models.recv_timeout(Duration::from_millis(50)) {
            Ok(m) if sent.contains(&m.msg.request_id) => {
                return SkillModel::from_json(&m.msg.model_json).map_err(|e| {
                    KbFetchError::BadModel {
                        task: task.into(),
                        message: e.to_string(),
                    }
                });
            }
            Ok(_) | Err(RecvError::Timeout) => {}
            Err(_) => return Err(KbFetchError::Bus("KB_TASK_MODEL closed".into())),
        }
        while let Ok(e) = errors.recv_timeout(Duration::ZERO) {
            if sent.contains(&e.msg.request_id) {
                return Err(KbFetchError::Refused {
                    task: task.into(),
                    request_id: e.msg.request_id,
                    code: e.msg.code,
                    message: e.msg.message,
                });
            }
        }
    }
    Err(KbFetchError::NoAnswer {
        task: task.into(),
        secs: timeout.as_secs_f64(),
    })
}
