//! The planner service core, independent of the transport: a `plan_request_t` in, a `plan_t` or
//! an `error_reply_t` out; and [`run`], the bus loop with a worker pool.

use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use apprentice_lcm::{Lcm, LcmError};
use apprentice_lcmtypes::apprentice::{error_reply_t, plan_request_t, plan_t};
use apprentice_lcmtypes::channels;
use apprentice_robot::Robot;
use apprentice_service::{error_reply, Clock, ServiceStats, Shutdown};

use crate::{plan, PlanError, Stopwatch};
use apprentice_contract::{Plan, PlanReport, PlanRequest};

pub const SERVICE: &str = "planner";

/// What the service answers to one request.
#[derive(Debug, Clone)]
pub enum Reply {
    Plan(Box<plan_t>),
    Error(error_reply_t),
}

/// Stateless per request; holds the robot model and the budget cap.
pub struct PlannerService {
    pub robot: Arc<Robot>,
    pub clock: Arc<dyn Clock>,
    /// Upper bound on any request's time budget (seconds).
    pub max_budget_s: f64,
}

impl PlannerService {
    pub fn new(robot: Arc<Robot>, clock: Arc<dyn Clock>, max_budget_s: f64) -> PlannerService {
        PlannerService {
            robot,
            clock,
            max_budget_s,
        }
    }

    fn error(&self, id: &str, code: i32, msg: impl Into<String>) -> Reply {
        Reply::Error(error_reply(self.clock.as_ref(), id, SERVICE, code, msg))
    }

    /// Serves one request, timed by the wall clock. The time budget is the smallest of the
    /// request's option, the header's deadline and the service's cap.
    pub fn handle(&self, msg: &plan_request_t) -> Reply {
        self.handle_with(msg, &Instant::now())
    }

    /// [`Self::handle`] timed by `stopwatch` (started with the request): the solver's budget and
    /// the reported solve time are its. The lock-step experiments pass [`crate::NoClock`] (no
    /// wall-clock budget, solve time 0) so that a run is deterministic and publishes exactly what
    /// the service would.
    pub fn handle_with(&self, msg: &plan_request_t, stopwatch: &dyn Stopwatch) -> Reply {
        let id = msg.header.request_id.as_str();
        if !msg.robot.is_empty() && msg.robot != self.robot.name {
            return self.error(
                id,
                error_reply_t::CODE_UNKNOWN_ROBOT,
                format!("this planner serves {}, not {}", self.robot.name, msg.robot),
            );
        }
        let mut req: PlanRequest = match serde_json::from_str(&msg.request_json) {
            Ok(r) => r,
            Err(e) => {
                let err = PlanError::Json {
                    message: e.to_string(),
                };
                return self.error(id, error_reply_t::CODE_MALFORMED, err.to_string());
            }
        };
        let mut budget = req.options.time_budget_s.min(self.max_budget_s);
        if msg.header.timeout_us > 0 {
            budget = budget.min(msg.header.timeout_us as f64 * 1e-6);
        }
        req.options.time_budget_s = budget.max(1e-3);
        match plan(&self.robot, &req, stopwatch) {
            Ok(p) => {
                let took = Duration::from_secs_f64(stopwatch.elapsed_s().max(0.0));
                Reply::Plan(Box::new(self.to_msg(id, &p, took)))
            }
            Err(e @ PlanError::WrongRobot { .. }) => {
                self.error(id, error_reply_t::CODE_UNKNOWN_ROBOT, e.to_string())
            }
            Err(e) => self.error(id, error_reply_t::CODE_MALFORMED, e.to_string()),
        }
    }

    /// The typed message of a plan (stamped with the service's clock).
    pub fn to_msg(&self, request_id: &str, p: &Plan, took: Duration) -> plan_t {
        let report_json = serde_json::to_string(&PlanReport::of(p)).unwrap_or_default();
        plan_t {
            utime: self.clock.now_utime(),
            request_id: request_id.to_string(),
            status: p.status.code(),
            plan_id: format!("{}-{}", self.robot.name, request_id),
            robot: self.robot.name.clone(),
            num_joints: p.joint_names.len() as i32,
            joint_names: p.joint_names.clone(),
            num_knots: p.q.len() as i32,
            q: p.q.clone(),
            t: p.t.clone(),
            max_position_m: p.report.max_position_m,
            max_rotation_rad: p.report.max_rotation_rad,
            solve_time_us: took.as_micros() as i64,
            report_json,
        }
    }
}

/// Subscribes to PLAN_REQUEST and answers on PLAN / ERROR_REPLY with `workers` threads until
/// `shutdown`. Undecodable messages are counted as errors (they carry no request id to echo).
pub fn run(
    lcm: &Lcm,
    service: Arc<PlannerService>,
    stats: Arc<ServiceStats>,
    shutdown: &Shutdown,
    workers: usize,
) -> Result<(), LcmError> {
    let sub = lcm.subscribe_on(channels::PLAN_REQUEST, 256)?;
    let (tx, rx) = mpsc::channel::<plan_request_t>();
    let rx = Arc::new(Mutex::new(rx));
    let mut handles = Vec::new();
    for w in 0..workers.max(1) {
        let rx = rx.clone();
        let service = service.clone();
        let stats = stats.clone();
        let lcm = lcm.clone();
        let h = std::thread::Builder::new()
            .name(format!("planner-{w}"))
            .spawn(move || loop {
                let next = rx.lock().unwrap_or_else(|p| p.into_inner()).recv();
                let Ok(msg) = next else { break };
                let sent = match service.handle(&msg) {
                    Reply::Plan(p) => lcm.publish_on(channels::PLAN, &p),
                    Reply::Error(e) => {
                        stats.count_error();
                        lcm.publish_on(channels::ERROR_REPLY, &e)
                    }
                };
                match sent {
                    Ok(()) => stats.count_out(),
                    Err(e) => log::warn!("planner: reply not sent: {e}"),
                }
            });
        match h {
            Ok(h) => handles.push(h),
            Err(e) => log::warn!("planner: worker {w} not started: {e}"),
        }
    }
    // Undecodable requests are dropped inside the subscription; count them as they show up
    // (after every receive, and once more at the end, so none is missed at shutdown).
    let mut decode_errors = 0;
    let mut count_undecodable = || {
        let d = sub.decode_errors();
        while decode_errors < d {
            decode_errors += 1;
            stats.count_in();
            stats.count_error();
        }
    };
    while !shutdown.requested() {
        let received = sub.recv_timeout(Duration::from_millis(100));
        count_undecodable();
        if let Ok(m) = received {
            stats.count_in();
            if tx.send(m.msg).is_err() {
                break;
            }
        }
    }
    count_undecodable();
    drop(tx);
    for h in handles {
        let _ = h.join();
    }
    Ok(())
}
