//! `apprentice replay ticks LOG`: what the reactive executor's controller did, per plan, from
//! the CONTROL_TICK messages of a log (issue 15): ticks logged and held, the logged rate, the
//! largest residual of every soft constraint (and the tick where it was largest), how often each
//! hard row was active, the largest measured force, solve and tick times.

use apprentice_lcm::Message;
use apprentice_lcmtypes::apprentice::control_tick_t;
use apprentice_lcmtypes::channels;
use apprentice_logger::reader::{Item, McapReader};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;

/// The largest residual of one soft constraint over a plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Residual {
    pub max_error: f64,
    /// The controller tick where it was largest.
    pub at_tick: i64,
    /// Largest orientation part, rad.
    pub max_rotation: f64,
}

/// One plan's logged ticks.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlanTicks {
    pub plan_id: String,
    /// CONTROL_TICK messages, and those of ticks held for a missed deadline.
    pub records: u64,
    pub held: u64,
    pub first_tick: i64,
    pub last_tick: i64,
    pub first_utime: i64,
    pub last_utime: i64,
    /// Per soft constraint `Kind[index]`.
    pub soft: BTreeMap<String, Residual>,
    /// Per hard row `Kind[index]`: records in which it was active.
    pub hard_active: BTreeMap<String, u64>,
    pub max_force_n: f64,
    pub max_solve_s: f64,
    pub max_tick_s: f64,
    pub max_iterations: i32,
}

impl PlanTicks {
    /// Logged records per second of the log's clock (None with fewer than two).
    pub fn rate_hz(&self) -> Option<f64> {
        (self.records > 1 && self.last_utime > self.first_utime).then(|| {
            (self.records - 1) as f64 / ((self.last_utime - self.first_utime) as f64 * 1e-6)
        })
    }

    fn add(&mut self, m: &control_tick_t) {
        if self.records == 0 {
            self.plan_id = m.plan_id.clone();
            self.first_tick = m.tick;
            self.first_utime = m.utime;
        }
        self.records += 1;
        self.held += u64::from(m.missed);
        self.first_tick = self.first_tick.min(m.tick);
        self.last_tick = self.last_tick.max(m.tick);
        self.first_utime = self.first_utime.min(m.utime);
        self.last_utime = self.last_utime.max(m.utime);
        for s in &m.soft {
            let r = self
                .soft
                .entry(format!("{}[{}]", s.kind, s.index))
                .or_insert(Residual {
                    max_error: f64::NEG_INFINITY,
                    at_tick: m.tick,
                    max_rotation: 0.0,
                });
            if s.error > r.max_error {
                r.max_error = s.error;
                r.at_tick = m.tick;
            }
            r.max_rotation = r.max_rotation.max(s.rotation);
        }
        for h in &m.active_hard {
            *self
                .hard_active
                .entry(format!("{}[{}]", h.kind, h.index))
                .or_insert(0) += 1;
        }
        for w in &m.wrench {
            let f = w.iter().take(3).map(|v| v * v).sum::<f64>().sqrt();
            self.max_force_n = self.max_force_n.max(f);
        }
        self.max_solve_s = self.max_solve_s.max(m.solve_time_s);
        self.max_tick_s = self.max_tick_s.max(m.tick_time_s);
        self.max_iterations = self.max_iterations.max(m.iterations);
    }

    pub fn to_json(&self) -> Value {
        json!({
            "plan_id": self.plan_id,
            "records": self.records,
            "held": self.held,
            "first_tick": self.first_tick,
            "last_tick": self.last_tick,
            "duration_s": (self.last_utime - self.first_utime) as f64 * 1e-6,
            "rate_hz": self.rate_hz(),
            "soft": self.soft.iter().map(|(k, r)| (k.clone(), json!({
                "max_error": r.max_error,
                "at_tick": r.at_tick,
                "max_rotation": r.max_rotation,
            }))).collect::<serde_json::Map<String, Value>>(),
            "hard_active": self.hard_active,
            "max_force_n": self.max_force_n,
            "max_solve_s": self.max_solve_s,
            "max_tick_s": self.max_tick_s,
            "max_iterations": self.max_iterations,
        })
    }
}

/// Every plan's CONTROL_TICK summary in `log`, in the order the plans first appear. A message
/// that does not decode is an error naming its offset.
pub fn summarize(log: &Path) -> anyhow::Result<Vec<PlanTicks>> {
    let mut r = McapReader::open(log)?;
    let mut plans: Vec<PlanTicks> = Vec::new();
    while let Some(item) = r.next_item()? {
        let Item::Message(m) = item else { continue };
        if m.channel.topic != channels::CONTROL_TICK.name() {
            continue;
        }
        let t = control_tick_t::decode(&m.data).map_err(|e| {
            anyhow::anyhow!(
                "{}: CONTROL_TICK message at offset {} does not decode: {e}",
                log.display(),
                m.offset
            )
        })?;
        match plans.iter_mut().find(|p| p.plan_id == t.plan_id) {
            Some(p) => p.add(&t),
            None => {
                let mut p = PlanTicks::default();
                p.add(&t);
                plans.push(p);
            }
        }
    }
    Ok(plans)
}

/// The summary as printed lines.
pub fn lines(plans: &[PlanTicks]) -> Vec<String> {
    let mut out = Vec::new();
    if plans.is_empty() {
        out.push("no CONTROL_TICK messages (not a reactive executor's log?)".to_string());
    }
    for p in plans {
        out.push(format!(
            "plan {}: {} ticks logged ({} held for a missed deadline), ticks {}..{} over {:.3} s{}; max force {:.2} N, max solve {:.0} us, max tick {:.0} us, max {} iterations",
            p.plan_id,
            p.records,
            p.held,
            p.first_tick,
            p.last_tick,
            (p.last_utime - p.first_utime) as f64 * 1e-6,
            p.rate_hz().map_or_else(String::new, |hz| format!(" ({hz:.1} Hz)")),
            p.max_force_n,
            p.max_solve_s * 1e6,
            p.max_tick_s * 1e6,
            p.max_iterations
        ));
        for (k, r) in &p.soft {
            out.push(format!(
                "  soft {k:<16} max residual {:.6} at tick {}{}",
                r.max_error,
                r.at_tick,
                if r.max_rotation > 0.0 {
                    format!(", max rotation {:.6} rad", r.max_rotation)
                } else {
                    String::new()
                }
            ));
        }
        for (k, n) in &p.hard_active {
            out.push(format!(
                "  hard {k:<16} active in {n} of {} ticks",
                p.records
            ));
        }
    }
    out
}
