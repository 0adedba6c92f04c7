#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may unwrap
//! `apprentice kb list|show|export|repair --store` on a damaged store (issue 19, finding 2): a
//! flipped bit mid-file made even `kb list` cut the log at that record, exit 0, nothing printed.

use std::path::Path;
use std::process::Command;

use apprentice_kb::store::{Kind, Store};

fn apprentice(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_apprentice"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

/// A store of `n` demos-kind records; the offset of every record.
fn store_with(dir: &Path, n: usize) -> Vec<usize> {
    let mut s = Store::open(dir).unwrap();
    for i in 0..n {
        s.put_json(
            Kind::Demo,
            &format!("k{i:03}"),
            serde_json::json!({ "i": i }),
        )
        .unwrap();
    }
    drop(s);
    let bytes = std::fs::read(dir.join("kb.log")).unwrap();
    let mut offs = Vec::new();
    let mut off = 16;
    while off < bytes.len() {
        offs.push(off);
        off += 8 + u32::from_le_bytes(bytes[off..off + 4].try_into().unwrap()) as usize;
    }
    offs
}

#[test]
fn reading_commands_refuse_a_damaged_store_and_write_nothing_repair_keeps_a_copy() {
    let dir = std::env::temp_dir().join(format!("apprentice-kb-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let offs = store_with(&dir, 360);
    let log = dir.join("kb.log");
    let mut bytes = std::fs::read(&log).unwrap();
    bytes[offs[179] + 8 + 3] ^= 0x20;
    std::fs::write(&log, &bytes).unwrap();
    let store = dir.to_str().unwrap();
    let export = dir.join("export");
    for args in [
        vec!["kb", "list", "--store", store],
        vec!["kb", "show", "--store", store, "--kind", "demo", "k000"],
        vec![
            "kb",
            "export",
            "--store",
            store,
            "--out",
            export.to_str().unwrap(),
        ],
        vec!["kb", "delete", "--store", store, "--kind", "demo", "k000"],
    ] {
        let (ok, stdout, stderr) = apprentice(&args);
        assert!(!ok, "{args:?} succeeded on a damaged store: {stdout}");
        assert!(
            stderr.contains(&format!("record at offset {} is damaged", offs[179])),
            "{args:?}: {stderr}"
        );
        assert!(
            stderr.contains(&format!(
                "next intact record is at offset {}, 180 intact records from there on",
                offs[180]
            )),
            "{stderr}"
        );
        assert!(stderr.contains("apprentice kb repair --store"), "{stderr}");
        assert_eq!(
            stderr.matches("damaged").count(),
            2,
            "printed once: {stderr}"
        );
        assert_eq!(
            std::fs::read(&log).unwrap(),
            bytes,
            "{args:?} wrote the store"
        );
    }
    // a missing store is an error for a reading command, and is not created
    let missing = dir.join("nope");
    let (ok, _, stderr) = apprentice(&["kb", "list", "--store", missing.to_str().unwrap()]);
    assert!(!ok && stderr.contains("open read-only"), "{stderr}");
    assert!(!missing.exists());

    let (ok, stdout, stderr) = apprentice(&["kb", "repair", "--store", store]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains(&format!(
            "damaged: {} bytes at offset {}",
            offs[180] - offs[179],
            offs[179]
        )),
        "{stdout}"
    );
    assert!(stdout.contains("kept 359 intact records"), "{stdout}");
    let backup = stdout
        .trim()
        .rsplit("the log as it was is in ")
        .next()
        .unwrap();
    assert_eq!(std::fs::read(backup).unwrap(), bytes);
    let (ok, stdout, stderr) = apprentice(&["kb", "list", "--store", store, "--kind", "demo"]);
    assert!(ok, "{stderr}");
    assert_eq!(stdout.lines().count(), 359);
    assert!(!stdout.contains("k179"));
    assert!(stdout.contains("k359"));
    let (ok, stdout, _) = apprentice(&["kb", "repair", "--store", store]);
    assert!(
        ok && stdout.contains("intact, 359 records; nothing written"),
        "{stdout}"
    );

    // repair is refused while the store is held
    let held = Store::open(&dir).unwrap();
    let (ok, _, stderr) = apprentice(&["kb", "repair", "--store", store]);
    assert!(!ok, "repair ran on a held store");
    assert!(
        stderr.contains(&format!("process {} holds its lock", std::process::id())),
        "{stderr}"
    );
    drop(held);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 19, finding 9: `kb import` of a demo under a stored id replaced it silently. Now it is
/// refused by name and the store keeps the first; `--replace` overwrites.
#[test]
fn import_refuses_a_stored_demo_id_unless_replace() {
    let dir = std::env::temp_dir().join(format!("apprentice-kb-import-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let data = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../services/kb/tests/data/extract-seed5/kb/button__push"
    );
    let read = |n: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(format!("{data}/{n}")).unwrap()).unwrap()
    };
    let first = read("button__push__000.json");
    let mut second = read("button__push__001.json");
    second["id"] = first["id"].clone();
    assert_ne!(first, second);
    let (a, b) = (dir.join("a.json"), dir.join("b.json"));
    std::fs::write(&a, first.to_string()).unwrap();
    std::fs::write(&b, second.to_string()).unwrap();
    let store = dir.join("store");
    let s = store.to_str().unwrap();
    let (ok, _, err) = apprentice(&["kb", "import", "--store", s, a.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (ok, _, err) = apprentice(&["kb", "import", "--store", s, b.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains(&format!("importing {}", b.display()))
            && err.contains(
                "ALREADY_EXISTS: demo \"button__push__000\" is already stored; delete it first or submit with --replace"
            ),
        "{err}"
    );
    let shown = |store: &Path| {
        let s = Store::open_read_only(store).unwrap();
        serde_json::to_value(s.get_demo("button__push__000").unwrap().unwrap()).unwrap()
    };
    assert_eq!(shown(&store)["keyframes"], first["keyframes"]);
    let (ok, out, err) = apprentice(&[
        "kb",
        "import",
        "--store",
        s,
        "--replace",
        b.to_str().unwrap(),
    ]);
    assert!(
        ok && out.contains("imported demo button__push__000"),
        "{err}"
    );
    assert_eq!(shown(&store)["keyframes"], second["keyframes"]);
    // An empty id is refused by name.
    let mut blank = first.clone();
    blank["id"] = "".into();
    std::fs::write(&a, blank.to_string()).unwrap();
    let (ok, _, err) = apprentice(&["kb", "import", "--store", s, a.to_str().unwrap()]);
    assert!(
        !ok && err.contains("demonstration has an empty id"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
