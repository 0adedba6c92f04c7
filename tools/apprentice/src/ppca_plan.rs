//! `apprentice ppca plan`: the product path that makes PPCA plans (issue 16). A model (a file or
//! a KB entry) bent to a target the perception sees: the target object's pose from OBJECT_POSES
//! (apprentice-perception; stale and invalid poses are not used), the robot's configuration from
//! ROBOT_STATE, the plan made by the executor's own prediction
//! (`apprentice_executor::reactive::ppca_plan`: the knots are the controller's predicted motion,
//! `PlanReport.ppca` the model and the target, so the approval digest covers both) and published
//! on PLAN, held by `apprentice-executor --mode reactive` until the operator approves that digest.
//!
//! Why a CLI and not the sequencer or the planner: the sequencer runs C-LEARN keyframe tasks step
//! by step (and CC-LfD through the planner) and has no notion of a latent path model, and the
//! planner answers PLAN_REQUEST with trajectory optimisation; a PPCA plan is one prediction of the
//! controller that the executor will run, so it is made with the executor's code, once, from what
//! is on the bus now: a command the operator (or a script) runs, like `apprentice ppca learn`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use apprentice_contract::{PpcaModel, PpcaPlan};
use apprentice_executor::reactive::{ppca_plan, ReactiveConfig};
use apprentice_lcm::Lcm;
use apprentice_lcmtypes::channels;
use apprentice_robot::nalgebra::Vector3;
use apprentice_robot::Robot;

#[derive(clap::Args)]
pub struct PlanArgs {
    /// The model (SkillModel JSON of family `ppca`, as `apprentice ppca learn` writes).
    #[arg(
        long,
        required_unless_present = "kb_entry",
        conflicts_with = "kb_entry"
    )]
    model: Option<PathBuf>,
    /// The model fetched from the running apprentice-kb (KB_TASK_FETCH) under this name.
    #[arg(long)]
    kb_entry: Option<String>,
    /// The perceived object (OBJECT_POSES) whose pose places the target.
    #[arg(long)]
    target_object: String,
    /// The target in the object's frame, metres (e.g. a hole's mouth above its centre).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0,0,0",
        allow_hyphen_values = true
    )]
    target_offset: Vec<f64>,
    /// The model is of a tool tip this far (m) along the effector's z axis; with `--axis-down`
    /// the effector's frame follows the model raised by this, and the target too.
    #[arg(long, default_value_t = 0.0)]
    tip: f64,
    /// Hold the effector's z axis pointing down (a hard axis lock, 0.02 rad); without it, Table
    /// I's soft orientation task holds the start's orientation.
    #[arg(long)]
    axis_down: bool,
    #[arg(long, default_value = "iiwa14")]
    robot: String,
    /// The end effector whose frame follows the model.
    #[arg(long, default_value = "flange")]
    effector: String,
    /// The plan's id [ppca-<object>-<unix ms>].
    #[arg(long)]
    plan_id: Option<String>,
    /// A knot every this many seconds of the predicted motion.
    #[arg(long, default_value_t = 0.1)]
    knot_dt: f64,
    /// The prediction must reach the path's end within this (s).
    #[arg(long, default_value_t = 30.0)]
    max_s: f64,
    /// The executor's control rate (`apprentice-executor --rate-hz`): the prediction ticks at it.
    #[arg(long, default_value_t = 200.0)]
    rate_hz: f64,
    /// The executor's force limit (`apprentice-executor --force-limit`), N.
    #[arg(long, default_value_t = 50.0)]
    force_limit: f64,
    /// How long to wait for the object's pose, the robot state and the KB (s).
    #[arg(long, default_value_t = 10.0)]
    timeout: f64,
    /// LCM URL [LCM_DEFAULT_URL].
    #[arg(long)]
    bus: Option<String>,
    /// One JSON object instead of the text.
    #[arg(long)]
    json: bool,
}

fn model_of(a: &PlanArgs, lcm: &Lcm) -> anyhow::Result<PpcaModel> {
    if let Some(path) = &a.model {
        return crate::ppca::read_model(path);
    }
    let name = a.kb_entry.as_deref().unwrap_or_default();
    let clock = apprentice_service::SystemClock;
    let m = apprentice_sequencer::kb_fetch::fetch_skill_model(
        lcm,
        name,
        "apprentice-ppca-plan",
        &clock,
        Duration::from_secs_f64(a.timeout),
        Duration::from_secs(1),
    )?;
    let family = m.family();
    let m = m
        .into_ppca()
        .map_err(|_| anyhow::anyhow!("the KB's model '{name}' is a {family} model, not ppca"))?;
    m.validate()
        .map_err(|e| anyhow::anyhow!("the KB's model '{name}': {e}"))?;
    Ok(m)
}

pub fn run(a: PlanArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.target_offset.len() == 3 && a.target_offset.iter().all(|v| v.is_finite()),
        "--target-offset: must be 3 finite numbers"
    );
    anyhow::ensure!(
        a.tip.is_finite() && (a.tip == 0.0 || a.axis_down),
        "--tip {}: needs --axis-down (the model is raised along the base's z, exact only while the tool points down)",
        a.tip
    );
    anyhow::ensure!(
        a.timeout > 0.0 && a.timeout.is_finite(),
        "--timeout: must be > 0"
    );
    anyhow::ensure!(
        a.knot_dt > 0.0 && a.max_s > 0.0,
        "--knot-dt and --max-s: must be > 0"
    );
    let robot = Robot::load(&a.robot).with_context(|| format!("robot {}", a.robot))?;
    anyhow::ensure!(
        robot.end_effector(&a.effector).is_some(),
        "--effector {}: not an end effector of {}",
        a.effector,
        a.robot
    );
    let cfg = ReactiveConfig {
        rate_hz: a.rate_hz,
        force_limit_n: a.force_limit,
        ..Default::default()
    };
    cfg.validate().map_err(anyhow::Error::msg)?;
    let lcm = Lcm::new_or_env(a.bus.as_deref())?;
    // Subscribed before the KB fetch, so the newest of each is there when it answers.
    let poses = lcm.subscribe_on(channels::OBJECT_POSES, 16)?;
    let states = lcm.subscribe_on(channels::ROBOT_STATE, 16)?;
    let model = model_of(&a, &lcm)?;
    anyhow::ensure!(
        model.dim() == 3,
        "model {}: dim {} (tool positions need 3)",
        model.name,
        model.dim()
    );

    let deadline = Instant::now() + Duration::from_secs_f64(a.timeout);
    let (mut object, mut state) = (None, None);
    let mut seen = std::collections::BTreeSet::new();
    let mut refused = Vec::new();
    while (object.is_none() || state.is_none()) && Instant::now() < deadline {
        while let Ok(m) = poses.recv_timeout(Duration::ZERO) {
            if m.msg.frame != "base" {
                refused.push(format!(
                    "OBJECT_POSES in frame '{}' (not base) ignored",
                    m.msg.frame
                ));
                continue;
            }
            let c = apprentice_sequencer::service::checked_perceived_poses(&m.msg);
            refused.extend(
                c.refused
                    .into_iter()
                    .filter(|r| r.contains(&format!("'{}'", a.target_object))),
            );
            seen.extend(c.poses.keys().cloned());
            if let Some(p) = c.poses.get(&a.target_object) {
                object = Some(*p);
            }
        }
        while let Ok(m) = states.recv_timeout(Duration::ZERO) {
            state = Some(m.msg);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let Some(object) = object else {
        anyhow::bail!(
            "no pose of '{}' on OBJECT_POSES (not stale) within {} s: is apprentice-perception running and does it see the object? (objects seen: {seen:?}{})",
            a.target_object,
            a.timeout,
            refused.first().map(|r| format!("; {r}")).unwrap_or_default()
        );
    };
    let Some(state) = state else {
        anyhow::bail!(
            "no ROBOT_STATE within {} s: is the robot (or apprentice-sim) running on this bus?",
            a.timeout
        );
    };
    let q = apprentice_sequencer::kin::full_q(&robot, &state, &robot.nominal)
        .map_err(|e| anyhow::anyhow!("ROBOT_STATE: {e}"))?;
    let off = Vector3::new(a.target_offset[0], a.target_offset[1], a.target_offset[2]);
    let at = object.translation() + object.rotation() * off;
    let pp = PpcaPlan {
        effector: a.effector.clone(),
        model: apprentice_ppca::usecase::shifted_up(&model, a.tip),
        target: [at.x, at.y, at.z + a.tip],
        axis_lock: a
            .axis_down
            .then(|| crate::ppca_experiment::axis_down().constraint),
    };
    let id = a.plan_id.clone().unwrap_or_else(|| {
        let ms = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_millis());
        format!("ppca-{}-{ms}", a.target_object)
    });
    let plan = ppca_plan(&robot, &cfg, &id, &q, &pp, a.knot_dt, a.max_s)
        .map_err(|e| anyhow::anyhow!("plan {id}: {e}"))?;
    let digest = apprentice_service::plan_digest(&plan).map_err(anyhow::Error::msg)?;
    lcm.publish_on(channels::PLAN, &plan)?;
    let duration = plan.t.last().copied().unwrap_or(0.0);
    let p = object.translation();
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "plan_id": id, "digest": digest, "knots": plan.num_knots, "duration_s": duration,
                "model": model.name, "object": a.target_object, "object_position": [p.x, p.y, p.z],
                "target": pp.target,
            })
        );
    } else {
        println!(
            "published PPCA plan {id} on PLAN: model {} ({} demos, {} basis functions) to '{}' at ({:.4}, {:.4}, {:.4}), effector {} target ({:.4}, {:.4}, {:.4}); {} knots over {duration:.2} s; digest {digest} (approve it to run)",
            model.name,
            model.demos,
            model.components(),
            a.target_object,
            p.x,
            p.y,
            p.z,
            a.effector,
            pp.target[0],
            pp.target[1],
            pp.target[2],
            plan.num_knots
        );
    }
    Ok(())
}
