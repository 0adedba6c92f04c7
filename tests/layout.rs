//! The dependency rule of the README's "Repository layout" section, checked against
//! `cargo metadata`: every workspace crate has a row (floor, path), and each of its dependencies on
//! another workspace crate (normal, dev or build) is on a lower floor or named in its row's
//! "may depend on (same floor)" column.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(Debug)]
struct Row {
    floor: u32,
    path: String,
    same_floor: BTreeSet<String>,
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Strips the backticks of a table cell's code spans.
fn names(cell: &str) -> Vec<String> {
    cell.split(',')
        .map(|s| s.trim().trim_matches('`').to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

/// The rows of the table whose header is `| floor | crate | path | what | may depend on ... |`.
fn rule_table(readme: &str) -> Result<BTreeMap<String, Row>, String> {
    let mut lines = readme.lines().skip_while(|l| {
        !(l.starts_with("| floor | crate | path |") && l.contains("may depend on"))
    });
    lines.next().ok_or("README has no dependency-rule table")?;
    lines.next(); // |---|
    let mut rows = BTreeMap::new();
    for line in lines.take_while(|l| l.starts_with('|')) {
        let cells: Vec<&str> = line.trim().trim_matches('|').split('|').collect();
        if cells.len() != 5 {
            return Err(format!("row with {} cells, not 5: {line}", cells.len()));
        }
        let floor = cells[0]
            .trim()
            .parse()
            .map_err(|e| format!("floor {:?}: {e}", cells[0]))?;
        let name = names(cells[1]).pop().ok_or(format!("no crate in {line}"))?;
        let row = Row {
            floor,
            path: names(cells[2]).pop().ok_or(format!("no path in {line}"))?,
            same_floor: names(cells[4]).into_iter().collect(),
        };
        if rows.insert(name.clone(), row).is_some() {
            return Err(format!("{name} has two rows"));
        }
    }
    Ok(rows)
}

struct Package {
    path: String,
    deps: BTreeSet<String>,
}

fn workspace() -> BTreeMap<String, Package> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(root())
        .output()
        .expect("run cargo metadata");
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m: Value = serde_json::from_slice(&out.stdout).unwrap();
    let root = root();
    let pkgs = m["packages"].as_array().unwrap();
    let members: BTreeSet<&str> = pkgs.iter().map(|p| p["name"].as_str().unwrap()).collect();
    pkgs.iter()
        .map(|p| {
            let manifest = Path::new(p["manifest_path"].as_str().unwrap());
            let dir = manifest.parent().unwrap().strip_prefix(&root).unwrap();
            let deps = p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| d["name"].as_str().unwrap())
                .filter(|d| members.contains(d))
                .map(str::to_string)
                .collect();
            (
                p["name"].as_str().unwrap().to_string(),
                Package {
                    path: dir.to_string_lossy().into_owned(),
                    deps,
                },
            )
        })
        .collect()
}

/// Every breach of the rule, one line each.
fn breaches(rows: &BTreeMap<String, Row>, pkgs: &BTreeMap<String, Package>) -> Vec<String> {
    let mut out = Vec::new();
    for (name, pkg) in pkgs {
        let Some(row) = rows.get(name) else {
            out.push(format!(
                "{name} ({}) has no row in the README's dependency-rule table",
                pkg.path
            ));
            continue;
        };
        if row.path != pkg.path {
            out.push(format!(
                "{name}: the table says {}, the crate is at {}",
                row.path, pkg.path
            ));
        }
        for dep in &pkg.deps {
            let Some(d) = rows.get(dep) else { continue };
            let allowed =
                d.floor < row.floor || (d.floor == row.floor && row.same_floor.contains(dep));
            if !allowed {
                out.push(format!(
                    "{name} (floor {}) depends on {dep} (floor {}), which the table does not allow",
                    row.floor, d.floor
                ));
            }
        }
    }
    for name in rows.keys().filter(|n| !pkgs.contains_key(*n)) {
        out.push(format!(
            "the table names {name}, which is not a workspace crate"
        ));
    }
    for (name, row) in rows {
        for s in &row.same_floor {
            match rows.get(s) {
                Some(d) if d.floor == row.floor => {}
                _ => out.push(format!(
                    "{name}: {s} in its same-floor column is not on floor {}",
                    row.floor
                )),
            }
        }
    }
    out
}

#[test]
fn the_workspace_keeps_the_readme_dependency_rule() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let rows = rule_table(&readme).unwrap();
    let pkgs = workspace();
    assert!(
        pkgs.len() >= 17,
        "only {} workspace crates found",
        pkgs.len()
    );
    let b = breaches(&rows, &pkgs);
    assert!(b.is_empty(), "dependency rule broken:\n{}", b.join("\n"));
}

#[test]
fn the_check_catches_a_service_on_another_service_or_an_experiment() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let rows = rule_table(&readme).unwrap();
    let mut pkgs = workspace();
    pkgs.get_mut("apprentice-sequencer").unwrap().deps.extend([
        "apprentice-planner".to_string(),
        "apprentice-experiments".to_string(),
    ]);
    pkgs.get_mut("apprentice-contract")
        .unwrap()
        .deps
        .insert("apprentice-robot".into());
    pkgs.insert(
        "apprentice-new".into(),
        Package {
            path: "services/new".into(),
            deps: BTreeSet::new(),
        },
    );
    let b = breaches(&rows, &pkgs);
    assert_eq!(
        b,
        [
            "apprentice-contract (floor 1) depends on apprentice-robot (floor 2), which the table does not allow",
            "apprentice-new (services/new) has no row in the README's dependency-rule table",
            "apprentice-sequencer (floor 3) depends on apprentice-experiments (floor 4), which the table does not allow",
            "apprentice-sequencer (floor 3) depends on apprentice-planner (floor 3), which the table does not allow",
        ]
    );
}

#[test]
fn a_malformed_table_is_named() {
    let bad = "| floor | crate | path | what | may depend on (same floor) |\n|---|\n| x | `a` | `p` | w | |\n";
    assert_eq!(
        rule_table(bad).unwrap_err(),
        "floor \" x \": invalid digit found in string"
    );
    assert_eq!(
        rule_table("no table").unwrap_err(),
        "README has no dependency-rule table"
    );
}
