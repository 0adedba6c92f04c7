//! `apprentice kb`: offline C-LEARN knowledge-base commands (learn, learn-task, score, requests),
//! direct access to a KB store directory (import, export, list, show, delete), and `kb remote ...`:
//! the same operations through the running `apprentice-kb` service over LCM.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use apprentice_contract::clearn::StepSource;
use apprentice_contract::{
    AxisRelation, Constraint, Demonstration, EffectorMap, FrameRef, KbEntry, LearnConfig, Pose,
    SkillModel, TaskModel,
};
use apprentice_experiments::generator::{score_entry, score_task, GroundTruth};
use apprentice_kb::store::{Kind, Store};
use apprentice_kb::{config_from_toml, learn_entry, learn_task, seeded_rng, TaskConfig};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Learn one KB entry per (object type, mode) from the labelled demos under DIR.
    Learn {
        #[arg(long)]
        demos: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Learner thresholds (TOML, fields of `LearnConfig`, including `[ablation]`).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Learn a task model from one task demo against a KB file.
    LearnTask {
        #[arg(long)]
        kb: PathBuf,
        #[arg(long)]
        demo: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Learn from a `demos generate` directory and score against its ground_truth.json.
    Score {
        #[arg(long)]
        dir: PathBuf,
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Planner requests of a task model for a robot, against the scene of a demo's first keyframe.
    Requests {
        #[arg(long)]
        task: PathBuf,
        /// Robot role map (JSON `EffectorMap`).
        #[arg(long)]
        map: PathBuf,
        /// Demonstration whose first keyframe gives object and hand poses.
        #[arg(long)]
        scene: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Import demos / entries / task models (JSON files, or arrays of them) into a store. A demo
    /// whose id is stored already is refused (ALREADY_EXISTS) unless --replace is given;
    /// entries and task models replace those of the same key (learning again replaces too).
    Import {
        #[arg(long)]
        store: PathBuf,
        /// Replace stored demos of the same id instead of refusing them.
        #[arg(long)]
        replace: bool,
        files: Vec<PathBuf>,
    },
    /// Export every stored record as OUT/<kind>/<key>.json (reads the store, never writes it).
    Export {
        #[arg(long)]
        store: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// List stored keys (reads the store, never writes it).
    List {
        #[arg(long)]
        store: PathBuf,
        /// demo, entry or task (default: all).
        #[arg(long)]
        kind: Option<String>,
    },
    /// Print one stored record (reads the store, never writes it).
    Show {
        #[arg(long)]
        store: PathBuf,
        #[arg(long)]
        kind: String,
        key: String,
    },
    /// The KB operations through the running `apprentice-kb` service, over LCM.
    Remote(crate::kb_remote::Args),
    /// Repair a damaged store: keep a copy of the log (kb.log.bak-<secs>), then rewrite it with
    /// every intact record. Refused while the KB service (or anything else) holds the store.
    Repair {
        #[arg(long)]
        store: PathBuf,
    },
    /// Delete one stored record.
    Delete {
        #[arg(long)]
        store: PathBuf,
        #[arg(long)]
        kind: String,
        key: String,
    },
}

/// A store opened for reading: no lock, nothing created or written; a torn tail is reported.
fn open_read_only(dir: &Path) -> anyhow::Result<Store> {
    let s = Store::open_read_only(dir)?;
    if let Some(t) = &s.recovery().torn_tail {
        eprintln!(
            "warning: {}: torn tail of {} bytes at offset {} ({}), ignored; the next writable open keeps a copy and cuts it",
            s.path().display(),
            t.len,
            t.offset,
            t.reason
        );
    }
    Ok(s)
}

fn read_config(path: &Option<PathBuf>) -> anyhow::Result<LearnConfig> {
    match path {
        Some(p) => Ok(config_from_toml(&std::fs::read_to_string(p)?)?),
        None => Ok(LearnConfig::default()),
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(path, serde_json::to_string_pretty(value)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}

fn json_files(dir: &Path, out: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .collect::<Result<_, _>>()?;
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let p = e.path();
        if p.is_dir() {
            json_files(&p, out)?;
        } else if p.extension().is_some_and(|x| x == "json") {
            out.push(p);
        }
    }
    Ok(())
}

/// Labelled demos under `dir`, grouped by `object_type/mode` (other JSON files are skipped).
fn labelled_demos(dir: &Path) -> anyhow::Result<BTreeMap<String, Vec<Demonstration>>> {
    let mut files = Vec::new();
    json_files(dir, &mut files)?;
    let mut groups: BTreeMap<String, Vec<Demonstration>> = BTreeMap::new();
    for f in files {
        let Ok(demo) = read_json::<Demonstration>(&f) else {
            continue;
        };
        if let Some(label) = &demo.label {
            groups.entry(label.key()).or_default().push(demo);
        }
    }
    Ok(groups)
}

fn axis_name(v: &[f64; 3]) -> String {
    let i = v.iter().position(|c| c.abs() > 0.5).unwrap_or(0);
    let sign = if v.get(i).copied().unwrap_or(1.0) < 0.0 {
        "-"
    } else {
        ""
    };
    format!("{sign}{}", ["x", "y", "z"][i])
}

fn describe(constraints: &[Constraint]) -> String {
    let parts: Vec<String> = constraints
        .iter()
        .map(|c| match c {
            Constraint::Tsr(t) => {
                let free: Vec<String> = (0..3)
                    .filter(|&i| t.position_bounds_m[i].hi - t.position_bounds_m[i].lo > 0.03)
                    .map(|i| {
                        let b = t.position_bounds_m[i];
                        format!("{}[{:+.3},{:+.3}]", ["x", "y", "z"][i], b.lo, b.hi)
                    })
                    .collect();
                format!("TSR {}", free.join(" "))
            }
            Constraint::PoseTarget(p) => format!(
                "pose ±{:.3} m{}",
                p.position_tolerance_m,
                p.orientation_tolerance_rad
                    .map_or(String::new(), |r| format!(" ±{r:.2} rad"))
            ),
            Constraint::AxisLock(a) => format!(
                "hand {} {} obj {} (±{:.1}°)",
                axis_name(&a.effector_axis),
                if a.relation == AxisRelation::Parallel {
                    "∥"
                } else {
                    "⊥"
                },
                axis_name(&a.frame_axis),
                a.tolerance_rad.to_degrees()
            ),
        })
        .collect();
    parts.join(" + ")
}

fn print_entry(e: &KbEntry) {
    println!(
        "{} ({} demos, {} keyframes)",
        e.key(),
        e.demos,
        e.keyframes.len()
    );
    for (k, kf) in e.keyframes.iter().enumerate() {
        for le in &kf.effectors {
            println!(
                "  kf{k} {:<5} {:?} {:>2} members: {}{}",
                le.role,
                le.gripper,
                kf.members,
                describe(&le.constraints),
                if le.move_in_line.is_some() {
                    format!("  | move-in-line from kf{}", k.saturating_sub(1))
                } else {
                    String::new()
                }
            );
        }
    }
}

fn print_task(m: &TaskModel) {
    println!("task {} roles {:?}", m.name, m.roles);
    for x in &m.matches {
        let runner = x.runner_up.as_ref().map_or(String::new(), |r| {
            format!(", runner-up {} {:.3} m", r.entry, r.distance_m)
        });
        println!(
            "  match kf{}-{} {:?} -> {} on {} ({:.3} m{runner})",
            x.first_keyframe, x.last_keyframe, x.roles, x.entry, x.object, x.distance_m
        );
    }
    for s in &m.steps {
        for e in s.effectors.iter().filter(|e| !e.hold) {
            let src = match &e.source {
                StepSource::Kb { entry, keyframe } => format!("{entry}#{keyframe}"),
                StepSource::Demo => "demo".into(),
                StepSource::Hold => "hold".into(),
            };
            let frame = match &e.goal.frame {
                FrameRef::Object { name } => format!("obj {name}"),
                FrameRef::PreviousKeyframe { .. } => "prev".into(),
                other => format!("{other:?}"),
            };
            println!(
                "  step kf{} {:<5} {:<22} [{frame}] {}{}",
                s.demo_keyframe,
                e.role,
                src,
                describe(&e.constraints),
                if e.move_in_line.is_some() {
                    "  | move-in-line"
                } else {
                    ""
                }
            );
        }
    }
}

fn store_kind(s: &str) -> anyhow::Result<Kind> {
    Kind::parse(s).with_context(|| format!("unknown kind {s:?} (demo, entry, task)"))
}

fn import_value(store: &mut Store, v: serde_json::Value, replace: bool) -> anyhow::Result<String> {
    if let serde_json::Value::Array(items) = v {
        let mut names = Vec::new();
        for item in items {
            names.push(import_value(store, item, replace)?);
        }
        return Ok(names.join(", "));
    }
    if v.get("keyframes").is_some() && v.get("id").is_some() {
        let d: Demonstration = serde_json::from_value(v)?;
        d.validate()?;
        if replace {
            store.put_demo(&d)?;
        } else {
            store.insert_demo(&d)?;
        }
        Ok(format!("demo {}", d.id))
    } else if v.get("mode").is_some() {
        let e: KbEntry = serde_json::from_value(v)?;
        store.put_entry(&e)?;
        Ok(format!("entry {}", e.key()))
    } else if v.get("steps").is_some() || v.get("family").is_some() {
        let t = SkillModel::from_value(v)?;
        store.put_task(&t)?;
        Ok(format!("task {} ({})", t.name(), t.family()))
    } else {
        bail!("not a demonstration, KB entry or task model")
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Cmd::Remote(a) => crate::kb_remote::run(a)?,
        Cmd::Learn {
            demos,
            out,
            config,
            seed,
        } => {
            let cfg = read_config(&config)?;
            let mut rng = seeded_rng(seed);
            let mut entries = Vec::new();
            for (key, group) in labelled_demos(&demos)? {
                let e = learn_entry(&group, &cfg, &mut rng)
                    .with_context(|| format!("learning {key}"))?;
                print_entry(&e);
                entries.push(e);
            }
            if entries.is_empty() {
                bail!("no labelled demonstrations under {}", demos.display());
            }
            write_json(&out, &entries)?;
            println!("wrote {} entries to {}", entries.len(), out.display());
        }
        Cmd::LearnTask {
            kb,
            demo,
            out,
            config,
        } => {
            let cfg = read_config(&config)?;
            let entries: Vec<KbEntry> = read_json(&kb)?;
            let d: Demonstration = read_json(&demo)?;
            let m = learn_task(&d, &entries, &cfg, &TaskConfig::default())?;
            print_task(&m);
            write_json(&out, &m)?;
        }
        Cmd::Score { dir, config, seed } => {
            let cfg = read_config(&config)?;
            let truth: GroundTruth = read_json(&dir.join("ground_truth.json"))?;
            let mut rng = seeded_rng(seed);
            let groups = labelled_demos(&dir.join("kb"))?;
            let mut entries = Vec::new();
            for spec in &truth.entries {
                let Some(group) = groups.get(&spec.key()) else {
                    bail!("no demos for {}", spec.key())
                };
                let e = learn_entry(group, &cfg, &mut rng)?;
                let s = score_entry(&e, spec);
                println!(
                    "{:<24} structure {} locks {}/{} tsr {}/{} lines {}/{} dims contained {}/{}",
                    s.entry,
                    if s.structure_ok() { "ok " } else { "BAD" },
                    s.locks_ok,
                    s.total,
                    s.tsr_decision_ok,
                    s.total,
                    s.line_ok,
                    s.total,
                    s.region_dims_contained,
                    s.region_dims_total
                );
                for p in &s.problems {
                    println!("    {p}");
                }
                entries.push(e);
            }
            let mut files = Vec::new();
            if dir.join("tasks").is_dir() {
                json_files(&dir.join("tasks"), &mut files)?;
            }
            for f in files {
                let d: Demonstration = read_json(&f)?;
                let Some(t) = truth
                    .tasks
                    .iter()
                    .find(|t| Some(&t.task) == d.task.as_ref())
                else {
                    continue;
                };
                let m = learn_task(&d, &entries, &cfg, &TaskConfig::default())?;
                let s = score_task(&m, t);
                println!(
                    "{:<24} matches {} move-in-line {}",
                    d.id,
                    if s.matches_ok { "ok" } else { "BAD" },
                    if s.lines_ok { "ok" } else { "BAD" }
                );
                for p in &s.problems {
                    println!("    {p}");
                }
            }
        }
        Cmd::Requests {
            task,
            map,
            scene,
            out,
        } => {
            let model: TaskModel = read_json(&task)?;
            let map: EffectorMap = read_json(&map)?;
            let demo: Demonstration = read_json(&scene)?;
            let Some(kf) = demo.keyframes.first() else {
                bail!("{} has no keyframes", scene.display())
            };
            let objects: BTreeMap<String, Pose> = kf
                .objects
                .iter()
                .map(|(k, o)| (k.clone(), o.pose))
                .collect();
            let hands: BTreeMap<String, Pose> = kf
                .effectors
                .iter()
                .map(|(k, e)| (k.clone(), e.pose))
                .collect();
            let reqs = model.plan_requests(&objects, &hands, &map)?;
            println!("{} segment requests for robot {}", reqs.len(), map.robot);
            write_json(&out, &reqs)?;
        }
        Cmd::Import {
            store,
            replace,
            files,
        } => {
            let mut s = Store::open(&store)?;
            for f in files {
                let v: serde_json::Value = read_json(&f)?;
                let what = import_value(&mut s, v, replace)
                    .with_context(|| format!("importing {}", f.display()))?;
                println!("imported {what}");
            }
        }
        Cmd::Export { store, out } => {
            let s = open_read_only(&store)?;
            let mut n = 0;
            for kind in [Kind::Demo, Kind::Entry, Kind::Task] {
                for key in s.keys(kind) {
                    if let Some(v) = s.get_json(kind, &key) {
                        let name = format!("{}.json", key.replace('/', "__"));
                        write_json(&out.join(format!("{kind:?}").to_lowercase()).join(name), v)?;
                        n += 1;
                    }
                }
            }
            println!("exported {n} records to {}", out.display());
        }
        Cmd::List { store, kind } => {
            let s = open_read_only(&store)?;
            let kinds = match kind {
                Some(k) => vec![store_kind(&k)?],
                None => vec![Kind::Demo, Kind::Entry, Kind::Task],
            };
            for k in kinds {
                for key in s.keys(k) {
                    println!("{:<6} {key}", format!("{k:?}").to_lowercase());
                }
            }
        }
        Cmd::Show { store, kind, key } => {
            let s = open_read_only(&store)?;
            let Some(v) = s.get_json(store_kind(&kind)?, &key) else {
                bail!("no {kind} {key:?} in the store")
            };
            println!("{}", serde_json::to_string_pretty(v)?);
        }
        Cmd::Repair { store } => {
            let r = apprentice_kb::store::repair(&store)?;
            for d in &r.damaged {
                println!(
                    "damaged: {} bytes at offset {}: {}",
                    d.len, d.offset, d.reason
                );
            }
            if let Some(t) = &r.torn_tail {
                println!(
                    "torn tail: {} bytes at offset {}: {}",
                    t.len, t.offset, t.reason
                );
            }
            match &r.backup {
                None => println!(
                    "{}: intact, {} records; nothing written",
                    r.path.display(),
                    r.records_kept
                ),
                Some(b) => println!(
                    "{}: kept {} intact records ({} -> {} bytes); the log as it was is in {}",
                    r.path.display(),
                    r.records_kept,
                    r.bytes_before,
                    r.bytes_after,
                    b.display()
                ),
            }
        }
        Cmd::Delete { store, kind, key } => {
            let mut s = Store::open(&store)?;
            if !s.delete(store_kind(&kind)?, &key)? {
                bail!("no {kind} {key:?} in the store");
            }
            println!("deleted {kind} {key}");
        }
    }
    Ok(())
}
