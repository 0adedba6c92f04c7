//! `apprentice robot ...`: list, show and evaluate the robot models of `robots/`.
use anyhow::{bail, Context};
use apprentice_contract::Pose;
use apprentice_robot::{find_robots, robot_search_dirs, DofKind, Robot, ROBOTS_DIR_ENV};
use clap::Subcommand;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: RobotCommand,
}

#[derive(Subcommand)]
enum RobotCommand {
    /// List the robots found (--robots-dir, $APPRENTICE_ROBOTS_DIR, the checkout's robots/);
    /// a robot whose config does not load is marked BROKEN with the reason.
    List,
    /// Print a robot's coordinates and limits, chains, end effectors and support contacts.
    Show {
        /// Robot name (see `robot list`) or path to its TOML/directory.
        robot: String,
        /// Also draw the collision geometry as a PNG (three orthographic views; links of a
        /// checked pair in contact in red) and list the shapes and the allowed pairs.
        #[arg(long)]
        collision: bool,
        /// With --collision: the PNG to write [<robot>-collision.png].
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// With --collision: draw this named pose instead of the nominal posture.
        #[arg(long)]
        pose: Option<String>,
    },
    /// Generate the allowed-collision list by sampling the configuration space (pairs adjacent,
    /// always or never in contact) and write it into the robot's TOML (a marked block that a
    /// rerun replaces; the rest of the file is kept).
    CollisionSetup {
        /// Robot name or path, as for `show`.
        robot: String,
        /// Configurations to sample.
        #[arg(long, default_value_t = 10000)]
        samples: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print the pairs; leave the TOML alone.
        #[arg(long)]
        dry_run: bool,
    },
    /// Print the pose of one frame in the base frame for a configuration.
    Fk {
        /// Robot name or path, as for `show`.
        robot: String,
        /// Frame (URDF link) whose pose to print.
        #[arg(long)]
        frame: String,
        /// Comma-separated coordinates: all of them in `show` order, those moving --frame (base
        /// to tip), or those of --group. Default: the nominal posture.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        q: Option<Vec<f64>>,
        /// The --q values are for this joint group; other coordinates stay nominal.
        #[arg(long)]
        group: Option<String>,
        /// Start from this named pose instead of the nominal posture.
        #[arg(long)]
        pose: Option<String>,
        /// Print `{"frame", "base", "pose": {"position": [x, y, z], "orientation": {"w", "x", "y",
        /// "z"}}}`: the pose JSON of plan requests.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        RobotCommand::List => {
            let dirs = robot_search_dirs();
            for d in dirs.iter().filter(|d| !d.exists) {
                eprintln!("warning: robot directory {d}");
            }
            let found = find_robots();
            if found.is_empty() {
                let dirs: Vec<String> = dirs.iter().map(|d| d.to_string()).collect();
                bail!(
                    "no robots found; searched {}. Name a directory of robots with --robots-dir or {ROBOTS_DIR_ENV}",
                    if dirs.is_empty() { "no directory".to_string() } else { dirs.join(", ") }
                );
            }
            // One robot per line: its name, or its name and why its config does not load.
            for r in found {
                match Robot::from_config_file(&r.config) {
                    Ok(_) => println!("{}", r.name),
                    Err(e) => println!(
                        "{}  BROKEN: {}",
                        r.name,
                        apprentice_service::error_chain(&e).replace('\n', " ")
                    ),
                }
            }
            Ok(())
        }
        RobotCommand::Show {
            robot,
            collision,
            out,
            pose,
        } => {
            let robot = load(&robot)?;
            show(&robot)?;
            if collision {
                show_collision(&robot, out, pose)?;
            }
            Ok(())
        }
        RobotCommand::CollisionSetup {
            robot,
            samples,
            seed,
            dry_run,
        } => crate::robot_collision::setup(&load(&robot)?, samples, seed, dry_run),
        RobotCommand::Fk {
            robot,
            frame,
            q,
            group,
            pose,
            json,
        } => fk(&load(&robot)?, &frame, q, group, pose, json),
    }
}

fn load(spec: &str) -> anyhow::Result<Robot> {
    Robot::load(spec).with_context(|| format!("loading robot `{spec}`"))
}

fn fmt_limit(x: f64) -> String {
    if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.to_string()
    } else {
        format!("{x:.4}")
    }
}

fn show(robot: &Robot) -> anyhow::Result<()> {
    let m = &robot.model;
    println!("robot: {}", robot.name);
    if !robot.description.is_empty() {
        println!("description: {}", robot.description);
    }
    println!("config: {}", robot.config_path.display());
    println!("urdf: {}", robot.urdf_path.display());
    println!(
        "base: {}{}",
        m.frames().first().map_or("?", |f| f.name.as_str()),
        if robot.config.floating_base {
            " (floating)"
        } else {
            " (fixed)"
        }
    );
    println!(
        "frames: {}, coordinates: {}, mass: {:.3} kg",
        m.frame_count(),
        m.dof_count(),
        m.total_mass()
    );
    println!("\ncoordinates (q order):");
    println!(
        "  {:>3}  {:<34} {:<9} {:>9} {:>9} {:>9} {:>9}",
        "#", "name", "kind", "lower", "upper", "velocity", "nominal"
    );
    let vel = robot.velocity_limits();
    for (i, d) in m.dofs().iter().enumerate() {
        let kind = match d.kind {
            DofKind::Revolute => "revolute",
            DofKind::Prismatic => "prismatic",
        };
        println!(
            "  {:>3}  {:<34} {:<9} {:>9} {:>9} {:>9} {:>9.4}",
            i,
            d.name,
            kind,
            fmt_limit(d.lower),
            fmt_limit(d.upper),
            fmt_limit(vel[i]),
            robot.nominal[i]
        );
    }
    println!("\njoint groups:");
    for g in &robot.joint_groups {
        let names: Vec<&str> = g.dofs.iter().map(|&d| m.dofs()[d].name.as_str()).collect();
        println!("  {}: {}", g.name, names.join(", "));
    }
    println!("\nend effectors:");
    for ee in &robot.end_effectors {
        let frame = frame_name(robot, ee.frame);
        println!(
            "  {}: frame {}, approach {:?}, closing {:?}{}",
            ee.name,
            frame,
            ee.approach_axis.as_slice(),
            ee.closing_axis.as_slice(),
            ee.group
                .as_ref()
                .map(|g| format!(", group {g}"))
                .unwrap_or_default()
        );
        if !ee.gripper_dofs.is_empty() {
            let names: Vec<&str> = ee
                .gripper_dofs
                .iter()
                .map(|&d| m.dofs()[d].name.as_str())
                .collect();
            println!("    gripper: {}", names.join(", "));
        }
        println!("    chain: {}", chain(robot, ee.frame).join(" -> "));
    }
    println!(
        "\ncamera mount: {}",
        robot
            .camera_mount
            .map(|f| frame_name(robot, f))
            .unwrap_or("none (fixed in the world)")
    );
    if !robot.support_contacts.is_empty() {
        println!("\nsupport contacts:");
        for c in &robot.support_contacts {
            let poly: Vec<String> = c
                .polygon
                .iter()
                .map(|[x, y]| format!("({x}, {y})"))
                .collect();
            println!(
                "  {}: frame {}, polygon {}",
                c.name,
                frame_name(robot, c.frame),
                poly.join(" ")
            );
        }
    }
    if !robot.poses.is_empty() {
        let names: Vec<&str> = robot.poses.iter().map(|p| p.name.as_str()).collect();
        println!("\nnamed poses: {}", names.join(", "));
    }
    Ok(())
}

fn show_collision(
    robot: &Robot,
    out: Option<std::path::PathBuf>,
    pose: Option<String>,
) -> anyhow::Result<()> {
    let cm = &robot.collision;
    println!("\ncollision shapes ({}):", cm.shapes().len());
    for s in cm.shapes() {
        let src = match s.source {
            apprentice_robot::collision::ShapeSource::Urdf => "urdf",
            apprentice_robot::collision::ShapeSource::Toml => "toml",
        };
        let t = s.origin.translation;
        println!(
            "  {:<28} {:?} at [{:.3}, {:.3}, {:.3}] ({src})",
            frame_name(robot, s.frame),
            s.primitive,
            t.x,
            t.y,
            t.z
        );
    }
    let allowed: Vec<_> = cm.allowed_pairs().collect();
    println!(
        "allowed pairs: {} (checked: {})",
        allowed.len(),
        cm.checked_pairs().len()
    );
    let q = match &pose {
        Some(p) => robot
            .pose(p)
            .with_context(|| format!("robot `{}` has no named pose `{p}`", robot.name))?
            .q
            .clone(),
        None => robot.nominal.clone(),
    };
    let out = out.unwrap_or_else(|| format!("{}-collision.png", robot.name).into());
    let contacts = crate::robot_collision::draw(robot, &q, &out)?;
    for (a, b, d) in &contacts {
        println!("in contact: {a} / {b} ({d:.4} m)");
    }
    println!("wrote {}", out.display());
    Ok(())
}

fn frame_name(robot: &Robot, id: apprentice_robot::FrameId) -> &str {
    robot.model.frame(id).map_or("?", |f| f.name.as_str())
}

/// The moving coordinates from the base to `frame`.
fn chain(robot: &Robot, frame: apprentice_robot::FrameId) -> Vec<String> {
    let m = &robot.model;
    m.chain_dofs(frame)
        .into_iter()
        .map(|d| m.dofs()[d].name.clone())
        .collect()
}

fn fk(
    robot: &Robot,
    frame: &str,
    q: Option<Vec<f64>>,
    group: Option<String>,
    pose: Option<String>,
    json: bool,
) -> anyhow::Result<()> {
    let m = &robot.model;
    let id = m.frame_id(frame).with_context(|| {
        format!(
            "robot `{}` has no frame `{frame}` (see `apprentice robot show {}`)",
            robot.name, robot.name
        )
    })?;
    let mut config = match &pose {
        Some(p) => robot
            .pose(p)
            .with_context(|| format!("robot `{}` has no named pose `{p}`", robot.name))?
            .q
            .clone(),
        None => robot.nominal.clone(),
    };
    let targets: Vec<usize> = match &group {
        Some(g) => robot
            .joint_group(g)
            .with_context(|| format!("robot `{}` has no joint group `{g}`", robot.name))?
            .dofs
            .clone(),
        // All coordinates, or, when --q has exactly one value per coordinate moving the frame
        // (e.g. 7 arm joints of a robot that also has a head), just those.
        None => match &q {
            Some(v) if v.len() != m.dof_count() && v.len() == m.chain_dofs(id).len() => {
                m.chain_dofs(id)
            }
            _ => (0..m.dof_count()).collect(),
        },
    };
    if let Some(values) = q {
        if values.len() != targets.len() {
            let names: Vec<&str> = targets.iter().map(|&d| m.dofs()[d].name.as_str()).collect();
            bail!(
                "--q has {} values, expected {} ({})",
                values.len(),
                targets.len(),
                names.join(", ")
            );
        }
        for (&d, v) in targets.iter().zip(values) {
            config[d] = v;
        }
    } else if group.is_some() {
        bail!("--group needs --q");
    }
    for v in m.limit_violations(&config, 1e-9) {
        log::warn!(
            "{} = {} is outside its limits [{}, {}]",
            m.dofs()[v.dof].name,
            v.value,
            v.lower,
            v.upper
        );
    }
    let mut state = m.new_state();
    m.forward_kinematics(&config, &mut state)?;
    let iso = state.pose(id)?.to_isometry();
    // The contract's pose: the same JSON a plan request's target takes.
    let pose = Pose::from_iso(&iso);
    if json {
        let out = serde_json::json!({
            "frame": frame,
            "base": frame_name_of_base(robot),
            "pose": pose,
        });
        println!("{out}");
    } else {
        let [x, y, z] = pose.position;
        let q = pose.orientation;
        let (r, pi, yaw) = iso.rotation.euler_angles();
        println!("frame: {frame} (in {})", frame_name_of_base(robot));
        println!("position: [{x:.6}, {y:.6}, {z:.6}]");
        println!(
            "orientation: {{w: {:.6}, x: {:.6}, y: {:.6}, z: {:.6}}}",
            q.w, q.x, q.y, q.z
        );
        println!("rpy: [{r:.6}, {pi:.6}, {yaw:.6}]");
    }
    Ok(())
}

fn frame_name_of_base(robot: &Robot) -> String {
    if robot.config.floating_base {
        "world".to_string()
    } else {
        robot
            .model
            .frames()
            .first()
            .map_or("base".to_string(), |f| f.name.clone())
    }
}
