//! `apprentice cclfd run NAME --bus ...`: a CC-LfD skill served by apprentice-kb, executed
//! through the services. The model is fetched from the KB (`KB_TASK_FETCH`; `--submit FILE`
//! stores it first with `KB_TASK_SUBMIT`), one waypoint sequence is sampled, and each waypoint
//! becomes a plan request (`apprentice_cclfd::plan`: the keyframe's predicates as constraints)
//! from the measured arm to it. A plan is approved only when its report is solved (with
//! `--auto-approve`; otherwise an operator approves it, e.g. `apprentice approve`, and the run
//! follows the executor); the next request starts where the arm then is. The summary is JSON
//! with the simulator's verdict (`SIM_SCENE_STATE` after the last motion).
use anyhow::{bail, Context};
use apprentice_cclfd::model::{sample, Waypoint};
use apprentice_cclfd::plan::plan_request;
use apprentice_contract::SkillModel;
use apprentice_lcm::{Lcm, Received, RecvError, TypedSubscription};
use apprentice_lcmtypes::apprentice::{
    error_reply_t, exec_status_t, kb_fetch_task_t, kb_submit_task_t, kb_task_model_t,
    plan_approval_t, plan_request_t, plan_t, request_header_t, sim_reset_t, sim_scene_state_t,
};
use apprentice_lcmtypes::bot_core::robot_state_t;
use apprentice_lcmtypes::channels;
use apprentice_robot::Robot;
use apprentice_service::{BusArgs, Clock, RequestIds, SystemClock};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::Unsuccessful;

#[derive(clap::Args)]
pub struct RunArgs {
    /// Name of the model in the KB.
    name: String,
    /// Submit this model file (SkillModel JSON from `cclfd learn`) to the KB first.
    #[arg(long)]
    submit: Option<PathBuf>,
    /// Sampling seed (also the planner's seed).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Approve each plan whose report is solved; without it an operator approves on the bus.
    #[arg(long)]
    auto_approve: bool,
    /// First reset the simulator (`SIM_RESET` with the robot back to its start posture; the
    /// checks' running values start again) and wait for its acknowledgement.
    #[arg(long)]
    reset_sim: bool,
    /// Seconds to wait for the KB, for each plan, and for each execution.
    #[arg(long, default_value_t = 60.0)]
    timeout: f64,
    #[command(flatten)]
    bus: BusArgs,
}

struct Bus {
    lcm: Lcm,
    ids: RequestIds,
    timeout: Duration,
    models: TypedSubscription<kb_task_model_t>,
    errors: TypedSubscription<error_reply_t>,
    plans: TypedSubscription<plan_t>,
    status: TypedSubscription<exec_status_t>,
    states: TypedSubscription<robot_state_t>,
    scenes: TypedSubscription<sim_scene_state_t>,
}

impl Bus {
    fn header(&self) -> request_header_t {
        request_header_t {
            utime: SystemClock.now_utime(),
            request_id: self.ids.next_id(),
            sender: "apprentice-cclfd-run".into(),
            timeout_us: self.timeout.as_micros() as i64,
        }
    }

    fn error_for(&self, id: &str) -> Option<error_reply_t> {
        while let Ok(e) = self.errors.recv_timeout(Duration::ZERO) {
            if e.msg.request_id == id {
                return Some(e.msg);
            }
        }
        None
    }

    /// Waits up to the timeout for a message on `sub` that `pick` accepts, polling every
    /// `poll`; an error reply naming `refusal` (a request id) ends the wait with its error.
    /// `silence` says what no answer at all means.
    fn wait_for<T: apprentice_lcm::Message, R>(
        &self,
        sub: &TypedSubscription<T>,
        poll: Duration,
        refusal: Option<&str>,
        mut pick: impl FnMut(Received<T>) -> Option<anyhow::Result<R>>,
        silence: impl FnOnce() -> String,
    ) -> anyhow::Result<R> {
        let deadline = Instant::now() + self.timeout;
        while Instant::now() < deadline {
            match sub.recv_timeout(poll) {
                Ok(m) => {
                    if let Some(r) = pick(m) {
                        return r;
                    }
                }
                Err(RecvError::Timeout) => {}
                Err(RecvError::Closed) => bail!("bus closed"),
            }
            if let Some(e) = refusal.and_then(|id| self.error_for(id)) {
                bail!(
                    "{} refused {} (code {}): {}",
                    e.service,
                    e.request_id,
                    e.code,
                    e.message
                );
            }
        }
        bail!("{} within {:?}", silence(), self.timeout)
    }

    fn kb_model(&self, id: &str) -> anyhow::Result<SkillModel> {
        self.wait_for(
            &self.models,
            Duration::from_millis(20),
            Some(id),
            |m| {
                (m.msg.request_id == id).then(|| {
                    SkillModel::from_json(&m.msg.model_json).context("the KB's model JSON")
                })
            },
            || format!("no reply to {id}: is apprentice-kb running?"),
        )
    }

    /// The measured configuration (every coordinate of `robot`, model order, clamped to the
    /// limits: the state is f32 on the wire), from a state received after `after` (utime).
    fn measured(&self, robot: &Robot, after: i64) -> anyhow::Result<Vec<f64>> {
        let lo = robot.model.lower_limits();
        let hi = robot.model.upper_limits();
        self.wait_for(
            &self.states,
            Duration::from_millis(50),
            None,
            |s| {
                (s.recv_utime >= after).then(|| {
                    let mut q = robot.nominal.clone();
                    for (n, v) in s.msg.joint_name.iter().zip(&s.msg.joint_position) {
                        if let Some(d) = robot.model.dof_index(n) {
                            q[d] = f64::from(*v);
                        }
                    }
                    for (i, v) in q.iter_mut().enumerate() {
                        *v = v.clamp(lo[i], hi[i]);
                    }
                    Ok(q)
                })
            },
            || format!("no robot state on {}", channels::ROBOT_STATE.name()),
        )
    }

    /// Reset the simulator, robot included; returns when a scene state echoes the reset.
    fn reset_sim(&self) -> anyhow::Result<()> {
        let header = self.header();
        let id = header.request_id.clone();
        self.lcm.publish_on(
            channels::SIM_RESET,
            &sim_reset_t {
                header,
                randomize: false,
                seed: 0,
                reset_robot: true,
            },
        )?;
        self.wait_for(
            &self.scenes,
            Duration::from_millis(50),
            Some(&id),
            |s| (s.msg.last_reset_id == id).then_some(Ok(())),
            || format!("simulator did not acknowledge reset {id}"),
        )
    }

    fn plan(&self, id: &str) -> anyhow::Result<plan_t> {
        self.wait_for(
            &self.plans,
            Duration::from_millis(20),
            Some(id),
            |p| (p.msg.request_id == id).then_some(Ok(p.msg)),
            || format!("no plan for {id}: is apprentice-planner running?"),
        )
    }

    /// The executor's final state for `plan_id` (done, failed, refused, stopped) and its detail.
    fn executed(&self, plan_id: &str) -> anyhow::Result<(i8, String)> {
        self.wait_for(
            &self.status,
            Duration::from_millis(20),
            None,
            |s| {
                let st = s.msg.state;
                let last = matches!(
                    st,
                    exec_status_t::STATE_DONE
                        | exec_status_t::STATE_FAILED
                        | exec_status_t::STATE_REFUSED
                        | exec_status_t::STATE_STOPPED
                );
                (s.msg.plan_id == plan_id && last).then_some(Ok((st, s.msg.detail)))
            },
            || format!("plan {plan_id} not executed"),
        )
    }

    /// A scene state received after `after` (utime).
    fn scene(&self, after: i64) -> anyhow::Result<sim_scene_state_t> {
        self.wait_for(
            &self.scenes,
            Duration::from_millis(50),
            None,
            |s| (s.recv_utime >= after).then_some(Ok(s.msg)),
            || {
                format!(
                    "no {}: is apprentice-sim running?",
                    channels::SIM_SCENE_STATE.name()
                )
            },
        )
    }
}

fn waypoint_json(w: &Waypoint) -> Value {
    json!({
        "keyframe": w.keyframe,
        "type": w.kind.as_str(),
        "constraints": w.constraints,
    })
}

pub fn run(a: RunArgs) -> anyhow::Result<Option<Unsuccessful>> {
    let lcm = a.bus.open()?;
    let bus = Bus {
        models: lcm.subscribe_on(channels::KB_TASK_MODEL, 10)?,
        errors: lcm.subscribe_on(channels::ERROR_REPLY, 100)?,
        plans: lcm.subscribe_on(channels::PLAN, 100)?,
        status: lcm.subscribe_on(channels::EXEC_STATUS, 1000)?,
        states: lcm.subscribe_on(channels::ROBOT_STATE, 1000)?,
        scenes: lcm.subscribe_on(channels::SIM_SCENE_STATE, 100)?,
        ids: RequestIds::new("cclfd-run"),
        timeout: Duration::from_secs_f64(a.timeout.max(0.0)),
        lcm,
    };
    if let Some(f) = &a.submit {
        let model_json =
            std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
        let header = bus.header();
        let id = header.request_id.clone();
        bus.lcm.publish_on(
            channels::KB_TASK_SUBMIT,
            &kb_submit_task_t { header, model_json },
        )?;
        let stored = bus.kb_model(&id)?;
        anyhow::ensure!(
            stored.name() == a.name,
            "{} holds model '{}', not '{}'",
            f.display(),
            stored.name(),
            a.name
        );
    }
    let header = bus.header();
    let id = header.request_id.clone();
    bus.lcm.publish_on(
        channels::KB_TASK_FETCH,
        &kb_fetch_task_t {
            header,
            task_name: a.name.clone(),
        },
    )?;
    let SkillModel::Cclfd(model) = bus.kb_model(&id)? else {
        bail!("KB model '{}' is not a CC-LfD model", a.name);
    };
    let robot = Robot::load(&model.robot)?;
    if a.reset_sim {
        bus.reset_sim()?;
    }
    let s = sample(&model, &robot, a.seed)?;
    let mut steps = Vec::new();
    let mut outcome: Option<String> = s.failed.as_ref().map(|f| format!("sampling: {f}"));
    // Robot states and scene states from now on (after a reset: from after it).
    let mut since = SystemClock.now_utime();
    if outcome.is_none() {
        for (i, w) in s.waypoints.iter().enumerate() {
            let start = bus.measured(&robot, since)?;
            let req = plan_request(
                &model,
                &robot,
                &start,
                i.checked_sub(1).map(|p| &s.waypoints[p]),
                w,
                i,
                a.seed,
            )?;
            let header = bus.header();
            let id = header.request_id.clone();
            bus.lcm.publish_on(
                channels::PLAN_REQUEST,
                &plan_request_t {
                    header,
                    robot: robot.name.clone(),
                    request_json: serde_json::to_string(&req)?,
                },
            )?;
            let plan = bus.plan(&id)?;
            let digest = apprentice_service::plan_digest(&plan)?;
            let mut step = waypoint_json(w);
            step["plan_id"] = json!(plan.plan_id);
            step["plan_status"] = json!(plan.status);
            step["max_position_m"] = json!(plan.max_position_m);
            step["max_rotation_rad"] = json!(plan.max_rotation_rad);
            step["solve_time_us"] = json!(plan.solve_time_us);
            if plan.status != plan_t::STATUS_SOLVED {
                outcome = Some(format!(
                    "keyframe {} (step {i}): plan {} not solved (status {}), not approved",
                    w.keyframe, plan.plan_id, plan.status
                ));
                steps.push(step);
                break;
            }
            if a.auto_approve {
                bus.lcm.publish_on(
                    channels::PLAN_APPROVAL,
                    &plan_approval_t {
                        header: bus.header(),
                        plan_id: plan.plan_id.clone(),
                        plan_digest: digest.clone(),
                        approve: true,
                        operator_name: "apprentice-cclfd-run --auto-approve".into(),
                    },
                )?;
            } else {
                eprintln!(
                    "keyframe {} (step {i}): plan {} solved; waiting for approval (apprentice approve --plan {} --digest {digest})",
                    w.keyframe, plan.plan_id, plan.plan_id
                );
            }
            let (st, detail) = bus.executed(&plan.plan_id)?;
            step["exec_state"] = json!(crate::operator::state_name(st));
            steps.push(step);
            since = SystemClock.now_utime();
            if st != exec_status_t::STATE_DONE {
                outcome = Some(format!(
                    "keyframe {} (step {i}): plan {} {}: {detail}",
                    w.keyframe,
                    plan.plan_id,
                    crate::operator::state_name(st)
                ));
                break;
            }
        }
    }
    let scene = bus.scene(since + 200_000)?;
    let checks: Vec<Value> = scene
        .checks
        .iter()
        .map(|c| {
            json!({"name": c.name, "ok": c.ok, "value": c.value, "relation": c.relation,
                   "threshold": c.threshold})
        })
        .collect();
    let executed = outcome.is_none();
    let summary = json!({
        "model": model.name,
        "robot": model.robot,
        "seed": a.seed,
        "waypoints": s.waypoints.len(),
        "skipped": s.skipped,
        "culled": s.culled,
        "executed": executed,
        "failed": outcome,
        "steps": steps,
        "sim": {"scene": scene.scene, "task": scene.task, "success": scene.success,
                "checks": checks},
    });
    println!("{}", serde_json::to_string(&summary)?);
    Ok((!(executed && scene.success)).then_some(Unsuccessful { code: 3 }))
}
