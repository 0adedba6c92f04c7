//! The planner service core, independent of the transport: a `plan_request_t` in, a `plan_t` or
//! an `error_reply_t` out; and [`run`], the bus loop with a worker pool.
//!
//! Requests wait in a bounded queue ([`PlannerService::queue_capacity`], default
//! [`QUEUE_CAPACITY`]): one that arrives when it is full is answered at once with `CODE_BUSY`.
//! Workers take the request with the earliest deadline (receive time + `header.timeout_us`;
//! requests without a timeout after all others, in arrival order). A request whose deadline
//! passes while it waits is answered `CODE_TIMEOUT` with a message starting `EXPIRED`, and not
//! planned; one that starts gets the time left before its deadline as its budget at most.

use std::collections::BinaryHeap;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use apprentice_lcm::{Lcm, LcmError};
use apprentice_lcmtypes::apprentice::{error_reply_t, heartbeat_t, plan_request_t, plan_t};
use apprentice_lcmtypes::channels;
use apprentice_robot::Robot;
use apprentice_service::{error_reply, Clock, ServiceStats, Shutdown};

use crate::{plan, PlanError, Stopwatch};
use apprentice_contract::{Plan, PlanReport, PlanRequest};

pub const SERVICE: &str = "planner";

/// Requests waiting for a worker, at most (the default of [`PlannerService::queue_capacity`]).
pub const QUEUE_CAPACITY: usize = 64;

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
    /// Requests waiting for a worker, at most; more are answered BUSY.
    pub queue_capacity: usize,
}

impl PlannerService {
    pub fn new(robot: Arc<Robot>, clock: Arc<dyn Clock>, max_budget_s: f64) -> PlannerService {
        PlannerService {
            robot,
            clock,
            max_budget_s,
            queue_capacity: QUEUE_CAPACITY,
        }
    }

    pub fn with_queue_capacity(mut self, capacity: usize) -> PlannerService {
        self.queue_capacity = capacity.max(1);
        self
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

/// A request waiting for a worker.
struct Waiting {
    /// `None`: the request set no timeout.
    deadline: Option<Instant>,
    received: Instant,
    seq: u64,
    msg: plan_request_t,
}

impl Waiting {
    /// Ordering key, smallest first: deadline (none = last), then arrival.
    fn key(&self) -> (bool, Option<Instant>, u64) {
        (self.deadline.is_none(), self.deadline, self.seq)
    }
}

impl PartialEq for Waiting {
    fn eq(&self, other: &Self) -> bool {
        self.key() == other.key()
    }
}
impl Eq for Waiting {}
impl PartialOrd for Waiting {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Waiting {
    /// Reversed: `BinaryHeap` pops the greatest, the queue wants the earliest deadline.
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.key().cmp(&self.key())
    }
}

#[derive(Default)]
struct Queue {
    heap: BinaryHeap<Waiting>,
    closed: bool,
}

fn lock(q: &Mutex<Queue>) -> std::sync::MutexGuard<'_, Queue> {
    q.lock().unwrap_or_else(|p| p.into_inner())
}

/// The EXPIRED answer to a request whose deadline passed in the queue.
fn expired(service: &PlannerService, w: &Waiting, now: Instant) -> Reply {
    service.error(
        &w.msg.header.request_id,
        error_reply_t::CODE_TIMEOUT,
        format!(
            "EXPIRED: request {} waited {:.3} s in the planner queue, past its deadline ({:.3} s timeout): not planned",
            w.msg.header.request_id,
            now.duration_since(w.received).as_secs_f64(),
            w.msg.header.timeout_us as f64 * 1e-6
        ),
    )
}

fn send_reply(lcm: &Lcm, stats: &ServiceStats, reply: Reply) {
    let sent = match reply {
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
    // OK only now: a peer that waits for an OK heartbeat knows its requests are heard.
    stats.set_state(
        heartbeat_t::STATE_OK,
        format!("robot {}, {} workers", service.robot.name, workers.max(1)),
    );
    let queue = Arc::new((Mutex::new(Queue::default()), Condvar::new()));
    let mut handles = Vec::new();
    for w in 0..workers.max(1) {
        let queue = queue.clone();
        let service = service.clone();
        let stats = stats.clone();
        let lcm = lcm.clone();
        let h = std::thread::Builder::new()
            .name(format!("planner-{w}"))
            .spawn(move || loop {
                let next = {
                    let (q, ready) = &*queue;
                    let mut g = lock(q);
                    loop {
                        if let Some(item) = g.heap.pop() {
                            break Some(item);
                        }
                        if g.closed {
                            break None;
                        }
                        g = ready.wait(g).unwrap_or_else(|p| p.into_inner());
                    }
                };
                let Some(mut item) = next else { break };
                let now = Instant::now();
                let reply = match item.deadline {
                    Some(d) if d <= now => expired(&service, &item, now),
                    Some(d) => {
                        // the budget is what is left of the deadline
                        let left = d.duration_since(now).as_micros().max(1);
                        item.msg.header.timeout_us = i64::try_from(left).unwrap_or(i64::MAX);
                        service.handle(&item.msg)
                    }
                    None => service.handle(&item.msg),
                };
                send_reply(&lcm, &stats, reply);
            });
        match h {
            Ok(h) => handles.push(h),
            Err(e) => log::warn!("planner: worker {w} not started: {e}"),
        }
    }
    let mut seq = 0u64;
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
        let received = sub.recv_timeout(Duration::from_millis(10));
        count_undecodable();
        let now = Instant::now();
        let (q, ready) = &*queue;
        // Requests whose deadline passed while they waited are answered now, not when a worker
        // gets to them (the earliest deadline is on top).
        let mut dead = Vec::new();
        {
            let mut g = lock(q);
            while g
                .heap
                .peek()
                .is_some_and(|w| w.deadline.is_some_and(|d| d <= now))
            {
                dead.extend(g.heap.pop());
            }
        }
        for w in &dead {
            send_reply(lcm, &stats, expired(&service, w, now));
        }
        let Ok(m) = received else { continue };
        stats.count_in();
        let msg = m.msg;
        let timeout_us = msg.header.timeout_us;
        let waiting = Waiting {
            deadline: (timeout_us > 0).then(|| now + Duration::from_micros(timeout_us as u64)),
            received: now,
            seq,
            msg,
        };
        seq += 1;
        let full = {
            let mut g = lock(q);
            if g.heap.len() >= service.queue_capacity {
                Some(waiting)
            } else {
                g.heap.push(waiting);
                None
            }
        };
        match full {
            None => ready.notify_one(),
            Some(w) => send_reply(
                lcm,
                &stats,
                service.error(
                    &w.msg.header.request_id,
                    error_reply_t::CODE_BUSY,
                    format!(
                        "planner queue is full ({} waiting): request {} not queued, send it again later",
                        service.queue_capacity, w.msg.header.request_id
                    ),
                ),
            ),
        }
    }
    count_undecodable();
    {
        let (q, ready) = &*queue;
        lock(q).closed = true;
        ready.notify_all();
    }
    for h in handles {
        let _ = h.join();
    }
    Ok(())
}
