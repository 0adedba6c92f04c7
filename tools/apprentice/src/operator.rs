//! Operator actions from the command line (the console, `apprentice-console`, sends the same
//! messages, built by `apprentice_service::operator`): `apprentice approve|reject
//! PLAN_ID`, `apprentice stop|pause|resume|clear-stop`. Each waits for the executor's answer: the
//! EXEC_STATUS or ERROR_REPLY that echoes the request id. An approval names the previewed plan's
//! content digest (`apprentice plans` prints it): the executor refuses one that does not match the
//! plan it holds under that id.
use anyhow::bail;
use apprentice_lcm::{Lcm, RecvError};
use apprentice_lcmtypes::apprentice::{exec_status_t, request_header_t};
use apprentice_lcmtypes::channels;
use apprentice_service::{operator, BusArgs, RequestIds, SystemClock};
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct ApproveArgs {
    /// The plan id shown with the plan preview (plan_t.plan_id).
    plan_id: String,
    /// The content digest shown with the preview (`apprentice plans`): lowercase hex SHA-256 of
    /// the plan as published. Required to approve; a reject needs none.
    #[arg(long, default_value = "")]
    digest: String,
    #[command(flatten)]
    common: Common,
}

#[derive(clap::Args)]
pub struct ControlArgs {
    #[command(flatten)]
    common: Common,
}

#[derive(clap::Args)]
struct Common {
    #[command(flatten)]
    bus: BusArgs,
    /// Seconds to wait for the executor's answer.
    #[arg(long, default_value_t = 5.0)]
    timeout: f64,
    /// Operator name recorded with approvals.
    #[arg(long, default_value = "cli")]
    operator: String,
}

pub use apprentice_service::operator::exec_state_name as state_name;

fn header(ids: &RequestIds, timeout: Duration) -> request_header_t {
    operator::header(&SystemClock, ids, "apprentice-cli", timeout)
}

/// Send with `send`, then wait for the answer that echoes the request id.
fn ask(
    c: &Common,
    send: impl FnOnce(&Lcm, request_header_t) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let lcm = c.bus.open()?;
    let statuses = lcm.subscribe_on(channels::EXEC_STATUS, 100)?;
    let errors = lcm.subscribe_on(channels::ERROR_REPLY, 100)?;
    let timeout = Duration::from_secs_f64(c.timeout.max(0.0));
    let h = header(&RequestIds::new("cli"), timeout);
    let id = h.request_id.clone();
    send(&lcm, h)?;
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Ok(e) = errors.recv_timeout(Duration::ZERO) {
            if e.msg.request_id == id {
                bail!("{} refused: {}", e.msg.service, e.msg.message);
            }
        }
        match statuses.recv_timeout(Duration::from_millis(20)) {
            Ok(s) if s.msg.request_id == id => {
                // A refusal arrives as both; prefer the error reply's wording.
                if s.msg.state == exec_status_t::STATE_REFUSED {
                    if let Ok(e) = errors.recv_timeout(Duration::from_millis(200)) {
                        if e.msg.request_id == id {
                            bail!("{} refused: {}", e.msg.service, e.msg.message);
                        }
                    }
                    bail!("refused: {}", s.msg.detail);
                }
                println!(
                    "{} {}: {}",
                    state_name(s.msg.state),
                    s.msg.plan_id,
                    s.msg.detail
                );
                return Ok(());
            }
            Ok(_) | Err(RecvError::Timeout) => {}
            Err(RecvError::Closed) => bail!("bus closed"),
        }
    }
    bail!("no answer to {id} within {timeout:?}: is apprentice-executor running on this bus?")
}

pub fn approve(a: ApproveArgs, approve: bool) -> anyhow::Result<()> {
    if approve && a.digest.is_empty() {
        bail!(
            "approve needs --digest HEX: the content digest of the plan you previewed (`apprentice plans` prints it beside the plan id)"
        );
    }
    let operator = a.common.operator.clone();
    ask(&a.common, |lcm, header| {
        let m = operator::approval(header, &a.plan_id, &a.digest, approve, &operator);
        Ok(lcm.publish_on(channels::PLAN_APPROVAL, &m)?)
    })
}

pub fn control(a: ControlArgs, command: i8) -> anyhow::Result<()> {
    ask(&a.common, |lcm, header| {
        Ok(lcm.publish_on(channels::EXEC_CONTROL, &operator::control(header, command))?)
    })
}

#[derive(clap::Args)]
pub struct PlansArgs {
    #[command(flatten)]
    bus: BusArgs,
    /// Stop after this many plans (default: until --timeout).
    #[arg(long)]
    count: Option<usize>,
    /// Seconds to listen.
    #[arg(long, default_value_t = 60.0)]
    timeout: f64,
}

/// One line per plan published on PLAN, with the digest an approval must name.
pub fn plans(a: PlansArgs) -> anyhow::Result<()> {
    let lcm = a.bus.open()?;
    let plans = lcm.subscribe_on(channels::PLAN, 100)?;
    let deadline = Instant::now() + Duration::from_secs_f64(a.timeout.max(0.0));
    let mut n = 0;
    while let Some(left) = deadline.checked_duration_since(Instant::now()) {
        if a.count.is_some_and(|c| n >= c) {
            break;
        }
        let p = match plans.recv_timeout(left) {
            Ok(m) => m.msg,
            Err(RecvError::Timeout) => break,
            Err(RecvError::Closed) => bail!("bus closed"),
        };
        n += 1;
        let digest = apprentice_service::plan_digest(&p)
            .map_err(|e| anyhow::anyhow!("plan {} does not encode: {e}", p.plan_id))?;
        println!(
            "{} robot {} status {} {} joints {} knots {:.2} s residual {:.2e} m {:.2e} rad digest {digest}",
            p.plan_id,
            p.robot,
            p.status,
            p.num_joints,
            p.num_knots,
            p.t.last().copied().unwrap_or(0.0),
            p.max_position_m,
            p.max_rotation_rad
        );
    }
    Ok(())
}
