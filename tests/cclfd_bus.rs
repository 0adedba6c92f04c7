//! CC-LfD through the services, each its own process on a real udpm bus (private network
//! namespace): models learned from the 2018 Sawyer pour recordings (services/cclfd/tests/data,
//! MIT) are submitted to apprentice-kb, fetched back and run by `apprentice cclfd run`: every
//! sampled waypoint a plan request to apprentice-planner with the keyframe's predicates as
//! constraints, approved only when solved, executed by apprentice-executor on apprentice-sim
//! (Sawyer, scene cclfd_pour), all logged by apprentice-logger. The verdict is the simulator's
//! (the cup upright until over the plate, then tipped there), not the learner's: the repaired
//! skill passes, the skill learned from the poor demonstrations alone tips the cup on the way.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::Message;
use apprentice_lcmtypes::apprentice::{heartbeat_t, plan_t};
use apprentice_tests::{isolated, repo_root, temp_dir, workspace_bin, ChildGuard};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn learn_task(task: &str, demos: &Path, name: &str, out: &Path) {
    let config = repo_root()
        .join("services/cclfd/tests/data")
        .join(task)
        .join("config.json");
    let o = Command::new(workspace_bin("apprentice"))
        .args(["cclfd", "learn", "--demos"])
        .arg(demos)
        .arg("--config")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(["--name", name])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Learns `NAME.json` (every raw demonstration of `task`: the repaired skill) and
/// `NAME-broken.json` (the poor ones alone, `poor_file(i)` for `i` in `poor`) into `dir`.
fn learn_repaired_and_broken(
    dir: &Path,
    task: &str,
    name: &str,
    poor: std::ops::RangeInclusive<u32>,
    poor_file: impl Fn(u32) -> String,
) {
    let data = repo_root()
        .join("services/cclfd/tests/data")
        .join(task)
        .join("raw");
    learn_task(task, &data, name, &dir.join(format!("{name}.json")));
    let only_poor = dir.join("poor");
    std::fs::create_dir_all(&only_poor).unwrap();
    for i in poor {
        let f = poor_file(i);
        std::fs::copy(data.join(&f), only_poor.join(&f)).unwrap();
    }
    let broken = format!("{name}-broken");
    learn_task(
        task,
        &only_poor,
        &broken,
        &dir.join(format!("{broken}.json")),
    );
}

fn spawn(bin: &str, args: &[&str]) -> ChildGuard {
    ChildGuard(Some(
        Command::new(workspace_bin(bin))
            .args(args)
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    ))
}

/// Simulator (Sawyer in `scene`), KB (a store in `dir`), planner and executor, each its own
/// process; and the logger into `logs` when given. Returns once every one of them serves.
fn start_stack(
    scene: &str,
    dir: &Path,
    logs: Option<&Path>,
) -> (Vec<ChildGuard>, Option<ChildGuard>) {
    let lcm = apprentice_lcm::Lcm::new("udpm://239.255.76.67:7667?ttl=0").unwrap();
    let heartbeats = lcm
        .subscribe_on(apprentice_lcmtypes::channels::HEARTBEAT, 1000)
        .unwrap();
    let logger = logs.map(|logs| {
        spawn(
            "apprentice-logger",
            &[
                "--out",
                logs.to_str().unwrap(),
                "--robot",
                "sawyer",
                "--no-foxglove",
            ],
        )
    });
    let store = dir.join("kb");
    let services = vec![
        spawn(
            "apprentice-sim",
            &[
                "--robot",
                "sawyer",
                "--scene",
                scene,
                "--camera-hz",
                "0",
                "--speed",
                "4",
            ],
        ),
        spawn(
            "apprentice-kb",
            &["--store", store.to_str().unwrap(), "--robot", "sawyer"],
        ),
        spawn("apprentice-planner", &["--robot", "sawyer"]),
        spawn("apprentice-executor", &["--robot", "sawyer"]),
    ];
    // Every service up and serving (the logger subscribed) before the first request.
    wait_serving(&heartbeats, services.iter().chain(logger.iter()));
    (services, logger)
}

/// Every step planned (solved) and executed (done); at least `min` of them, one holding
/// constraints 1 and 2 together.
fn all_steps_ran(summary: &Value, min: usize) {
    let steps = summary["steps"].as_array().unwrap();
    assert!(steps.len() >= min, "{summary}");
    assert!(
        steps
            .iter()
            .all(|s| s["plan_status"] == 0 && s["exec_state"] == "done"),
        "{summary}"
    );
    assert!(steps
        .iter()
        .any(|s| s["constraints"] == serde_json::json!([1, 2])));
}

/// `apprentice cclfd run NAME --submit MODEL --seed 0 --auto-approve --reset-sim`: exit code
/// and JSON summary.
fn run(name: &str, model: &Path) -> (Option<i32>, Value) {
    let o = Command::new(workspace_bin("apprentice"))
        .args(["cclfd", "run", name, "--submit"])
        .arg(model)
        .args([
            "--seed",
            "0",
            "--auto-approve",
            "--reset-sim",
            "--timeout",
            "30",
        ])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    let summary = serde_json::from_str(out.lines().last().unwrap_or("null")).unwrap_or_else(|e| {
        panic!(
            "cclfd run {name}: {e}\n{out}\n{}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    // Kept as a test artifact: the README's figures for these runs are read from here.
    let dir = repo_root().join("target/cclfd-bus-artifacts");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join(format!("{name}.json")),
        out.lines().last().unwrap_or(""),
    )
    .unwrap();
    (o.status.code(), summary)
}

/// Waits until every child has published a heartbeat in state OK.
fn wait_serving<'a>(
    heartbeats: &apprentice_lcm::TypedSubscription<heartbeat_t>,
    children: impl Iterator<Item = &'a ChildGuard>,
) {
    let mut waiting: BTreeSet<u32> = children.map(|g| g.0.as_ref().unwrap().id()).collect();
    let deadline = Instant::now() + Duration::from_secs(60);
    while !waiting.is_empty() {
        assert!(
            Instant::now() < deadline,
            "no heartbeat from pids {waiting:?}"
        );
        if let Ok(h) = heartbeats.recv_timeout(Duration::from_millis(100)) {
            if h.msg.state == heartbeat_t::STATE_OK {
                waiting.remove(&(h.msg.pid as u32));
            }
        }
    }
}

fn check(summary: &Value, name: &str) -> (bool, f64) {
    let c = summary["sim"]["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == name)
        .unwrap_or_else(|| panic!("no check {name} in {summary}"));
    (c["ok"].as_bool().unwrap(), c["value"].as_f64().unwrap())
}

fn plan_ids(summary: &Value) -> Vec<String> {
    summary["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["plan_id"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn a_cclfd_pour_learned_from_the_recordings_runs_on_the_simulated_sawyer_through_the_services() {
    if !isolated(
        "a_cclfd_pour_learned_from_the_recordings_runs_on_the_simulated_sawyer_through_the_services",
    ) {
        return;
    }
    let dir = temp_dir("cclfd-bus");
    // Repaired: the 3 poor demonstrations + the constrained one; broken: the 3 poor ones.
    learn_repaired_and_broken(&dir, "cup_pour_repair", "pour", 1..=3, |i| {
        format!("poor_raw_demonstration{i}.json")
    });
    let logs = dir.join("logs");
    let (mut services, logger) = start_stack("cclfd_pour", &dir, Some(&logs));

    let (code, good) = run("pour", &dir.join("pour.json"));
    assert_eq!(code, Some(0), "{good}");
    assert_eq!(good["executed"], true, "{good}");
    assert!(good["failed"].is_null(), "{good}");
    all_steps_ran(&good, 10);
    let steps = good["steps"].as_array().unwrap();
    assert_eq!(steps.len() as u64, good["waypoints"].as_u64().unwrap());
    // The 4 constraint-transition keyframes of the repaired pour are among the waypoints, and
    // the upright constraint (2) reached the planner.
    let ct = steps
        .iter()
        .filter(|s| s["type"] == "constraint_transition")
        .count();
    assert_eq!(ct, 4, "{good}");
    assert_eq!(good["sim"]["task"], "pour");
    assert_eq!(good["sim"]["success"], true, "{good}");
    let (ok, tilt_away) = check(&good, "cup_max_tilt_away_from_plate_deg");
    assert!(ok && tilt_away < 20.0, "{good}");
    let (ok, d) = check(&good, "plate_distance_m");
    assert!(ok && d < 0.10, "{good}");
    let (ok, tilt) = check(&good, "cup_tilt_deg");
    assert!(ok && tilt > 90.0, "{good}");

    // The skill learned from the poor demonstrations plans and executes too, and the simulator
    // sees the cup tip far from the plate.
    let (code, bad) = run("pour-broken", &dir.join("pour-broken.json"));
    assert_eq!(code, Some(3), "{bad}");
    assert_eq!(bad["executed"], true, "{bad}");
    assert_eq!(bad["sim"]["success"], false, "{bad}");
    let (ok, tilt_away) = check(&bad, "cup_max_tilt_away_from_plate_deg");
    assert!(!ok && tilt_away > 45.0, "{bad}");

    for g in services.iter_mut().rev() {
        assert!(g.terminate(5).unwrap().success());
    }
    assert!(logger.unwrap().terminate(10).unwrap().success());

    // The log holds both runs' queries and plans, as LCM and as JSON copies.
    let files: Vec<_> = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let c = apprentice_logger::reader::Contents::read(&files[0]).unwrap();
    assert!(c.error.is_none(), "{:?}", c.error);
    let on = |topic: &str| -> Vec<&[u8]> {
        c.messages
            .iter()
            .filter(|m| m.channel.topic == topic)
            .map(|m| m.data.as_slice())
            .collect()
    };
    let logged: BTreeSet<String> = on("PLAN")
        .iter()
        .map(|d| plan_t::decode(d).unwrap().plan_id)
        .collect();
    let ran: BTreeSet<String> = plan_ids(&good).into_iter().chain(plan_ids(&bad)).collect();
    assert_eq!(logged, ran);
    assert_eq!(on("PLAN/json").len(), ran.len());
    let requests: Vec<Value> = on("PLAN_REQUEST/json")
        .iter()
        .map(|d| {
            let m: Value = serde_json::from_slice(d).unwrap();
            serde_json::from_str(m["request_json"].as_str().unwrap()).unwrap()
        })
        .collect();
    assert_eq!(requests.len(), ran.len());
    assert!(requests
        .iter()
        .all(|r| r["robot"] == "sawyer" && r["effectors"][0]["ee_frame"] == "right_hand"));
    // The upright predicate as an axis lock on the hand's x axis, held at every knot.
    let locks = requests
        .iter()
        .filter(|r| {
            r["knot_constraints"].as_array().is_some_and(|k| {
                k.iter().any(|k| {
                    k["constraints"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .any(|c| c["type"] == "axis_lock")
                })
            })
        })
        .count();
    assert!(
        locks >= 5,
        "{locks} requests hold the cup upright along the segment"
    );
    let submits = on("KB_TASK_SUBMIT/json");
    assert_eq!(submits.len(), 2);
    assert!(on("EXEC_STATUS").len() > ran.len());
    assert!(!on("SIM_SCENE_STATE").is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_cclfd_placement_learned_from_the_recordings_avoids_the_hidden_obstacle_through_the_services() {
    if !isolated(
        "a_cclfd_placement_learned_from_the_recordings_avoids_the_hidden_obstacle_through_the_services",
    ) {
        return;
    }
    let dir = temp_dir("cclfd-bus-place");
    learn_repaired_and_broken(&dir, "place_atop_repair", "place", 0..=2, |i| {
        format!("poor_demonstration{i}.json")
    });
    let (mut services, _) = start_stack("cclfd_place", &dir, None);
    // The repaired skill keeps the hand above the safe height over the obstacle and ends in
    // the zone.
    let (code, good) = run("place", &dir.join("place.json"));
    assert_eq!(code, Some(0), "{good}");
    assert_eq!(good["sim"]["task"], "place");
    all_steps_ran(&good, 5);
    assert_eq!(check(&good, "max_obstacle_depth_m"), (true, 0.0), "{good}");
    let (ok, d) = check(&good, "zone_distance_m");
    assert!(ok && d < 0.05, "{good}");
    // The skill of the poor demonstrations ends in the zone too, through the obstacle.
    let (code, bad) = run("place-broken", &dir.join("place-broken.json"));
    assert_eq!(code, Some(3), "{bad}");
    assert_eq!(bad["executed"], true, "{bad}");
    let (ok, depth) = check(&bad, "max_obstacle_depth_m");
    assert!(!ok && depth > 0.05, "{bad}");
    assert!(check(&bad, "zone_distance_m").0, "{bad}");
    for g in services.iter_mut().rev() {
        assert!(g.terminate(5).unwrap().success());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
