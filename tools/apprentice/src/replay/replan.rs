//! `apprentice replay replan`: every `plan_request_t` of a log solved again in-process by the
//! planner (robot model from the log's `robot/*.toml` + `robot/*.urdf` attachments, clock set to
//! the request's log time) and compared with the logged answer (`plan_t` or `error_reply_t` with
//! the same request id).

use anyhow::{bail, Context};
use apprentice_lcm::Message;
use apprentice_lcmtypes::apprentice::{error_reply_t, plan_request_t, plan_t};
use apprentice_lcmtypes::channels;
use apprentice_logger::reader::Contents;
use apprentice_logger::schema::Catalog;
use apprentice_logger::session::Session;
use apprentice_logger::writer::{FileWriter, WriterOptions};
use apprentice_planner::service::{PlannerService, Reply};
use apprentice_robot::Robot;
use apprentice_service::ManualClock;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

/// Channel of the re-planned plans in the diff MCAP.
pub const REPLAN_CHANNEL: &str = "PLAN_REPLAN";

#[derive(Debug, Default)]
pub struct ReplanSummary {
    pub passed: usize,
    pub failed: usize,
    pub lines: Vec<String>,
}

enum Answer {
    Plan(plan_t),
    Error(error_reply_t),
}

fn robot_from(c: &Contents) -> anyhow::Result<Robot> {
    let find = |suffix: &str| {
        c.attachments
            .iter()
            .find(|(n, _, _)| n.starts_with("robot/") && n.ends_with(suffix))
    };
    let (Some(toml), Some(urdf)) = (find(".toml"), find(".urdf")) else {
        bail!("the log has no robot/*.toml and robot/*.urdf attachments (log with --robot)");
    };
    let t = std::str::from_utf8(&toml.2).context("robot TOML attachment is not UTF-8")?;
    let u = std::str::from_utf8(&urdf.2).context("robot URDF attachment is not UTF-8")?;
    Robot::from_strs(t, u)
        .with_context(|| format!("robot from attachments {} + {}", toml.0, urdf.0))
}

fn describe(a: &Answer) -> String {
    match a {
        Answer::Plan(p) => format!("plan status {}", p.status),
        Answer::Error(e) => format!("error code {}", e.code),
    }
}

/// Compare one logged answer with the new one; `None` when they agree.
fn compare(old: &Answer, new: &Answer, tol: f64) -> (Option<String>, String) {
    match (old, new) {
        (Answer::Plan(a), Answer::Plan(b)) => {
            if a.status != b.status {
                return (
                    Some(format!("status {} -> {}", a.status, b.status)),
                    String::new(),
                );
            }
            if a.joint_names != b.joint_names || a.q.len() != b.q.len() {
                return (
                    Some(format!(
                        "shape {} joints x {} knots -> {} x {}",
                        a.joint_names.len(),
                        a.q.len(),
                        b.joint_names.len(),
                        b.q.len()
                    )),
                    String::new(),
                );
            }
            let mut worst = (0.0f64, 0usize, 0usize);
            for (k, (qa, qb)) in a.q.iter().zip(&b.q).enumerate() {
                for (j, (x, y)) in qa.iter().zip(qb).enumerate() {
                    let d = (x - y).abs();
                    if d > worst.0 || d.is_nan() {
                        worst = (d, k, j);
                    }
                }
            }
            let dt =
                a.t.iter()
                    .zip(&b.t)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0f64, f64::max);
            let detail = format!(
                "max |dq| {:.2e} (knot {}, {}), max |dt| {:.2e}, residual {:.2e} -> {:.2e} m",
                worst.0,
                worst.1,
                a.joint_names.get(worst.2).map_or("-", |s| s.as_str()),
                dt,
                a.max_position_m,
                b.max_position_m
            );
            if worst.0.is_nan() || worst.0 > tol || dt > tol {
                (Some(detail.clone()), detail)
            } else {
                (None, detail)
            }
        }
        (Answer::Error(a), Answer::Error(b)) if a.code == b.code => (None, String::new()),
        _ => (
            Some(format!("{} -> {}", describe(old), describe(new))),
            String::new(),
        ),
    }
}

/// Writes the `request_json` of every logged plan request (id containing `filter`, when given)
/// to `dir/<request id>.json`, reporting one line per request with its logged answer.
pub fn dump_requests(
    path: &Path,
    dir: &Path,
    filter: Option<&str>,
    report: &mut dyn FnMut(String),
) -> anyhow::Result<usize> {
    let c = Contents::read(path)?;
    if let Some(e) = &c.error {
        bail!("{e}");
    }
    let answers = logged_answers(&c)?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut n = 0;
    for r in logged_requests(&c) {
        let (_, req) = r?;
        let id = &req.header.request_id;
        if filter.is_some_and(|f| !id.contains(f)) {
            continue;
        }
        // Pretty-printed when it parses; written as logged otherwise (that is the finding).
        let text = serde_json::from_str::<serde_json::Value>(&req.request_json)
            .and_then(|v| serde_json::to_string_pretty(&v))
            .unwrap_or_else(|_| req.request_json.clone());
        let safe: String = id
            .chars()
            .map(|ch| {
                if ch.is_ascii_alphanumeric() || "-_.".contains(ch) {
                    ch
                } else {
                    '_'
                }
            })
            .collect();
        let file = dir.join(format!("{safe}.json"));
        std::fs::write(&file, text).with_context(|| format!("writing {}", file.display()))?;
        let answer = answers.get(id).map_or_else(
            || "no answer".to_string(),
            |a| match a {
                Answer::Plan(p) => format!(
                    "{} {:.4} m / {:.4} rad",
                    describe(a),
                    p.max_position_m,
                    p.max_rotation_rad
                ),
                Answer::Error(_) => describe(a),
            },
        );
        report(format!("{}: {answer}", file.display()));
        n += 1;
    }
    Ok(n)
}

fn is(m: &apprentice_logger::reader::MessageItem, t: &str) -> bool {
    m.channel.message_encoding == "lcm"
        && m.channel.metadata.get("lcm.type").map(String::as_str) == Some(t)
}

/// Logged answers by request id (the first error reply, or the plan).
/// Every logged plan request in log order, decoded (lazily: the caller stops at the first that
/// does not decode), with its message.
fn logged_requests(
    c: &Contents,
) -> impl Iterator<Item = anyhow::Result<(&apprentice_logger::reader::MessageItem, plan_request_t)>>
{
    c.messages
        .iter()
        .filter(|m| is(m, plan_request_t::TYPE_NAME))
        .map(|m| {
            let req = plan_request_t::decode(&m.data)
                .with_context(|| format!("plan request at offset {}", m.offset))?;
            Ok((m, req))
        })
}

fn logged_answers(c: &Contents) -> anyhow::Result<HashMap<String, Answer>> {
    let mut answers: HashMap<String, Answer> = HashMap::new();
    for m in &c.messages {
        if is(m, plan_t::TYPE_NAME) {
            let p =
                plan_t::decode(&m.data).with_context(|| format!("plan at offset {}", m.offset))?;
            answers.insert(p.request_id.clone(), Answer::Plan(p));
        } else if is(m, error_reply_t::TYPE_NAME) {
            let e = error_reply_t::decode(&m.data)
                .with_context(|| format!("error reply at offset {}", m.offset))?;
            answers
                .entry(e.request_id.clone())
                .or_insert(Answer::Error(e));
        }
    }
    Ok(answers)
}

pub fn replan(path: &Path, tol: f64, diff: Option<&Path>) -> anyhow::Result<ReplanSummary> {
    let c = Contents::read(path)?;
    if let Some(e) = &c.error {
        bail!("{e}");
    }
    let robot = Arc::new(robot_from(&c)?);
    let answers = logged_answers(&c)?;
    let mut diff_writer = match diff {
        Some(p) => {
            let catalog = Arc::new(Catalog::new(apprentice_lcmtypes::TYPES)?);
            let mut session = Session::new(0, format!("replan of {}", path.display()));
            for (name, media_type, data) in &c.attachments {
                session
                    .attachments
                    .push(apprentice_logger::session::Attachment {
                        name: name.clone(),
                        media_type: media_type.clone(),
                        data: data.clone(),
                    });
            }
            Some(FileWriter::create(p, catalog, &session, &WriterOptions::default())?.0)
        }
        None => None,
    };
    let mut out = ReplanSummary::default();
    for r in logged_requests(&c) {
        let (m, req) = r?;
        let id = req.header.request_id.clone();
        let clock = Arc::new(ManualClock::new((m.log_time / 1000) as i64));
        let service = PlannerService::new(robot.clone(), clock, f64::INFINITY);
        let new = match service.handle(&req) {
            Reply::Plan(p) => Answer::Plan(*p),
            Reply::Error(e) => Answer::Error(e),
        };
        let Some(old) = answers.get(&id) else {
            out.failed += 1;
            out.lines.push(format!(
                "FAIL {id}: no logged answer (now {})",
                describe(&new)
            ));
            continue;
        };
        let (problem, detail) = compare(old, &new, tol);
        match problem {
            None => {
                out.passed += 1;
                out.lines
                    .push(format!("pass {id}: {} {detail}", describe(old)));
            }
            Some(p) => {
                out.failed += 1;
                out.lines.push(format!("FAIL {id}: {p}"));
            }
        }
        if let Some(w) = diff_writer.as_mut() {
            w.write(channels::PLAN_REQUEST.name(), &m.data, m.log_time, None)?;
            if let Answer::Plan(p) = old {
                w.write(channels::PLAN.name(), &p.encode()?, m.log_time, None)?;
            }
            if let Answer::Plan(p) = &new {
                w.write(REPLAN_CHANNEL, &p.encode()?, m.log_time, None)?;
            }
        }
    }
    if let Some(w) = diff_writer {
        w.finish()?;
    }
    if out.passed + out.failed == 0 {
        bail!("{} holds no plan requests", path.display());
    }
    Ok(out)
}
