//! What the log needs to know about every LCM type, all from the generated code
//! (`apprentice_lcmtypes::TYPES`; the code generator computed it from the `.lcm` files): the
//! MCAP schema text (`.lcm` source of the type and of every type it uses), the JSON schema of its
//! JSON form, and whether the payload starts with a `utime` (then that is the message's publish
//! time).

use apprentice_lcm::registry::TypeInfo;
use serde_json::Value;
use std::collections::HashMap;

/// Types whose messages also get a JSON copy (the product's own queries, replies and plans), so
/// that generic MCAP viewers show them without an LCM plugin. A type joins by adding its name
/// here; names not (yet) in the registry are ignored.
pub const JSON_COPY_TYPES: &[&str] = &[
    "apprentice.kb_demo_t",
    "apprentice.kb_learn_entry_t",
    "apprentice.kb_query_t",
    "apprentice.kb_learn_task_t",
    "apprentice.kb_fetch_task_t",
    "apprentice.kb_delete_t",
    "apprentice.kb_reply_t",
    "apprentice.kb_task_model_t",
    "apprentice.error_reply_t",
    "apprentice.heartbeat_t",
    "apprentice.object_poses_t",
    "apprentice.plan_request_t",
    "apprentice.plan_t",
    "apprentice.plan_approval_t",
    "apprentice.task_step_t",
    "apprentice.exec_status_t",
];

#[derive(Debug, thiserror::Error)]
pub enum SchemaError {
    #[error("the generated JSON schema of {type_name} is not JSON: {source}")]
    Json {
        type_name: &'static str,
        #[source]
        source: serde_json::Error,
    },
}

/// One known LCM type, ready to be written as an MCAP schema.
#[derive(Debug, Clone)]
pub struct LoggedType {
    pub info: TypeInfo,
    /// MCAP schema data (encoding `lcm`): `.lcm` sources joined by separator lines
    /// ([`apprentice_lcm::Message::LCM_SCHEMA`]).
    pub lcm_schema: String,
    /// JSON schema (draft 2020-12) of the JSON form, present for [`JSON_COPY_TYPES`].
    pub json_schema: Option<Value>,
    /// The encoding starts with `int64_t utime` (own or of a leading header struct): wire bytes
    /// 8..16 hold it (big-endian); it becomes the MCAP publish time.
    pub utime_first: bool,
}

/// Every type of a registry, by fingerprint.
#[derive(Debug, Clone, Default)]
pub struct Catalog {
    by_fingerprint: HashMap<u64, LoggedType>,
}

impl Catalog {
    /// Build from a registry (normally `apprentice_lcmtypes::TYPES`).
    pub fn new(types: &[TypeInfo]) -> Result<Catalog, SchemaError> {
        let mut by_fingerprint = HashMap::new();
        for t in types {
            by_fingerprint.insert(t.fingerprint, logged_type(t)?);
        }
        Ok(Catalog { by_fingerprint })
    }

    pub fn by_fingerprint(&self, fp: u64) -> Option<&LoggedType> {
        self.by_fingerprint.get(&fp)
    }

    /// The type of a payload (first 8 bytes = fingerprint).
    pub fn by_payload(&self, payload: &[u8]) -> Option<&LoggedType> {
        self.by_fingerprint(fingerprint_of(payload)?)
    }

    pub fn len(&self) -> usize {
        self.by_fingerprint.len()
    }

    pub fn is_empty(&self) -> bool {
        self.by_fingerprint.is_empty()
    }
}

/// The fingerprint an LCM payload starts with, if it has 8 bytes.
pub fn fingerprint_of(payload: &[u8]) -> Option<u64> {
    Some(u64::from_be_bytes(payload.get(..8)?.try_into().ok()?))
}

fn logged_type(t: &TypeInfo) -> Result<LoggedType, SchemaError> {
    let json_schema = match t.json_schema {
        Some(text) if JSON_COPY_TYPES.contains(&t.name) => Some(
            serde_json::from_str(text).map_err(|source| SchemaError::Json {
                type_name: t.name,
                source,
            })?,
        ),
        _ => None,
    };
    Ok(LoggedType {
        info: *t,
        lcm_schema: t.lcm_schema.to_string(),
        json_schema,
        utime_first: t.utime_first,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn every_project_type_is_catalogued_from_its_generated_schema() {
        let cat = Catalog::new(apprentice_lcmtypes::TYPES).unwrap();
        assert_eq!(cat.len(), apprentice_lcmtypes::TYPES.len());
        for t in apprentice_lcmtypes::TYPES {
            let lt = cat.by_fingerprint(t.fingerprint).unwrap();
            assert_eq!(lt.lcm_schema, t.lcm_schema, "{}", t.name);
            assert!(lt.lcm_schema.starts_with(t.source), "{}", t.name);
            // JSON schemas for the JSON copies only, titled with the type.
            assert_eq!(
                lt.json_schema.is_some(),
                JSON_COPY_TYPES.contains(&t.name),
                "{}",
                t.name
            );
            if let Some(js) = &lt.json_schema {
                assert_eq!(js["title"], t.name);
            }
        }
    }

    #[test]
    fn robot_state_schema_carries_its_member_types_and_utime_first() {
        let cat = Catalog::new(apprentice_lcmtypes::TYPES).unwrap();
        let fp =
            <apprentice_lcmtypes::bot_core::robot_state_t as apprentice_lcm::Message>::FINGERPRINT;
        let lt = cat.by_fingerprint(fp).unwrap();
        assert!(lt.utime_first);
        assert!(lt.lcm_schema.contains("struct position_3d_t"));
        assert!(lt.json_schema.is_none());
    }
}
