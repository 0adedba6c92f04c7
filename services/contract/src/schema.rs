//! The JSON payloads carried inside LCM messages, and their JSON Schemas.
//!
//! Each [`Payload`] names the Rust type, the LCM fields that carry it and its schema file under
//! `lcmtypes/schemas/` (generated from the Rust types by `schemars`, draft 2020-12, committed and
//! drift-checked like the generated LCM code: `tools/regen-lcmtypes.sh`). A golden example of each
//! payload lives in `lcmtypes/schemas/examples/`; a C or Python peer reads and writes these
//! messages from the schema alone.

use schemars::{schema_for, Schema};

use crate::{Demonstration, KbEntry, PlanReport, PlanRequest, SkillModel};

/// One JSON payload of the bus.
#[derive(Debug, Clone, Copy)]
pub struct Payload {
    /// File stem: `lcmtypes/schemas/<name>.schema.json`, `lcmtypes/schemas/examples/<name>.json`.
    pub name: &'static str,
    /// The Rust type, for people.
    pub rust_type: &'static str,
    /// `package.type.field` of every LCM field carrying it.
    pub carried_in: &'static [&'static str],
    pub schema: fn() -> Schema,
    /// Reads a JSON text as this payload and writes it back (the check every golden example passes).
    pub round_trip: fn(&str) -> Result<serde_json::Value, String>,
}

fn round_trip<T: serde::de::DeserializeOwned + serde::Serialize>(
    text: &str,
) -> Result<serde_json::Value, String> {
    let v: T = serde_json::from_str(text).map_err(|e| e.to_string())?;
    serde_json::to_value(&v).map_err(|e| e.to_string())
}

/// Every JSON payload of the bus.
pub const PAYLOADS: &[Payload] = &[
    Payload {
        name: "plan_request",
        rust_type: "apprentice_contract::PlanRequest",
        carried_in: &["apprentice.plan_request_t.request_json"],
        schema: || schema_for!(PlanRequest),
        round_trip: round_trip::<PlanRequest>,
    },
    Payload {
        name: "plan_report",
        rust_type: "apprentice_contract::PlanReport",
        carried_in: &["apprentice.plan_t.report_json"],
        schema: || schema_for!(PlanReport),
        round_trip: round_trip::<PlanReport>,
    },
    Payload {
        name: "demonstration",
        rust_type: "apprentice_contract::Demonstration",
        carried_in: &[
            "apprentice.kb_demo_t.demo_json",
            "apprentice.kb_reply_t.items_json (kind demo)",
        ],
        schema: || schema_for!(Demonstration),
        round_trip: round_trip::<Demonstration>,
    },
    Payload {
        name: "kb_entry",
        rust_type: "apprentice_contract::KbEntry",
        carried_in: &["apprentice.kb_reply_t.items_json (kind entry)"],
        schema: || schema_for!(KbEntry),
        round_trip: round_trip::<KbEntry>,
    },
    Payload {
        name: "skill_model",
        rust_type: "apprentice_contract::SkillModel",
        carried_in: &[
            "apprentice.kb_task_model_t.model_json",
            "apprentice.kb_submit_task_t.model_json",
            "apprentice.kb_reply_t.items_json (kind task)",
        ],
        schema: || schema_for!(SkillModel),
        round_trip: round_trip::<SkillModel>,
    },
];

/// The payload named `name`.
pub fn payload(name: &str) -> Option<&'static Payload> {
    PAYLOADS.iter().find(|p| p.name == name)
}

/// The schema file's text: pretty JSON with a trailing newline.
pub fn schema_text(p: &Payload) -> String {
    let mut s = serde_json::to_string_pretty(&(p.schema)()).unwrap_or_default();
    s.push('\n');
    s
}

/// A schema file that differs from what this build generates.
#[derive(Debug, Clone, PartialEq)]
pub struct Stale {
    pub path: std::path::PathBuf,
    /// The file is missing (else its text differs).
    pub missing: bool,
}

/// Writes every payload's schema to `dir/<name>.schema.json`, or with `check` only compares:
/// the files that are (or were) stale. Files of no payload are reported too, as stale.
pub fn write_all(dir: &std::path::Path, check: bool) -> std::io::Result<Vec<Stale>> {
    let mut stale = Vec::new();
    if !check {
        std::fs::create_dir_all(dir)?;
    }
    for p in PAYLOADS {
        let path = dir.join(format!("{}.schema.json", p.name));
        let want = schema_text(p);
        let have = std::fs::read_to_string(&path).ok();
        if have.as_deref() != Some(want.as_str()) {
            stale.push(Stale {
                path: path.clone(),
                missing: have.is_none(),
            });
            if !check {
                std::fs::write(&path, want)?;
            }
        }
    }
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(stem) = name.strip_suffix(".schema.json") {
                if payload(stem).is_none() {
                    stale.push(Stale {
                        path: e.path(),
                        missing: false,
                    });
                }
            }
        }
    }
    Ok(stale)
}

/// One LCM string field that carries a payload (`carried_in` read as a path).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Carrier {
    /// `package.type` of the LCM message.
    pub lcm_type: &'static str,
    /// The string (or string array) field holding the JSON text.
    pub field: &'static str,
}

impl Payload {
    /// [`Payload::carried_in`] as message type and field (a trailing note such as
    /// `(kind demo)` says when the field carries this payload and is dropped); entries that are
    /// not `package.type.field` are left out.
    pub fn carriers(&self) -> impl Iterator<Item = Carrier> + '_ {
        self.carried_in.iter().filter_map(|c| {
            let path = c.split_whitespace().next()?;
            let (lcm_type, field) = path.rsplit_once('.')?;
            lcm_type
                .contains('.')
                .then_some(Carrier { lcm_type, field })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_carrier_is_a_type_and_a_field() {
        for p in PAYLOADS {
            let carriers: Vec<Carrier> = p.carriers().collect();
            assert_eq!(carriers.len(), p.carried_in.len(), "{}", p.name);
        }
        let demo = payload("demonstration").unwrap();
        assert_eq!(
            demo.carriers().collect::<Vec<_>>(),
            [
                Carrier {
                    lcm_type: "apprentice.kb_demo_t",
                    field: "demo_json"
                },
                Carrier {
                    lcm_type: "apprentice.kb_reply_t",
                    field: "items_json"
                }
            ]
        );
    }
}
