//! What the log needs to know about every LCM type, all from generated code: from
//! `apprentice_lcmtypes::TYPES` (the code generator computed it from the `.lcm` files) the MCAP
//! schema text (`.lcm` source of the type and of every type it uses), the JSON schema of its JSON
//! form, and whether the payload starts with a `utime` (then that is the message's publish time);
//! from `apprentice_contract::schema::PAYLOADS` (schemars, from the Rust types) the JSON Schema of
//! every JSON payload a string field carries (plan requests, plan reports, demonstrations, KB
//! entries, skill models).
//!
//! A JSON copy keeps the LCM envelope (request id, robot, typed trajectory), so its schema is the
//! envelope's; a field that carries a payload is described as JSON text of that payload with
//! JSON Schema's `contentMediaType: "application/json"` and `contentSchema` (the payload's schema
//! under the document's `$defs`, as `<payload>` and `<payload>.<definition>`).

use apprentice_contract::schema::{Payload, PAYLOADS};
use apprentice_lcm::registry::TypeInfo;
use serde_json::{json, Map, Value};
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
    "apprentice.kb_submit_task_t",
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
        Some(text) if JSON_COPY_TYPES.contains(&t.name) => {
            let mut v = serde_json::from_str(text).map_err(|source| SchemaError::Json {
                type_name: t.name,
                source,
            })?;
            describe_payloads(t.name, &mut v);
            Some(v)
        }
        _ => None,
    };
    Ok(LoggedType {
        info: *t,
        lcm_schema: t.lcm_schema.to_string(),
        json_schema,
        utime_first: t.utime_first,
    })
}

/// Mark every field of `type_name` that carries a payload (several payloads: any of them) with
/// the payloads' schemas, hoisted into the document's `$defs`.
fn describe_payloads(type_name: &str, schema: &mut Value) {
    let mut fields: Vec<(&str, Vec<&Payload>)> = Vec::new();
    for p in PAYLOADS {
        for c in p.carriers().filter(|c| c.lcm_type == type_name) {
            match fields.iter_mut().find(|(f, _)| *f == c.field) {
                Some((_, ps)) => ps.push(p),
                None => fields.push((c.field, vec![p])),
            }
        }
    }
    for (field, payloads) in fields {
        let refs: Vec<Value> = payloads
            .iter()
            .map(|p| json!({ "$ref": format!("#/$defs/{}", p.name) }))
            .collect();
        let content = match <[Value; 1]>::try_from(refs) {
            Ok([one]) => one,
            Err(refs) => json!({ "anyOf": refs }),
        };
        // The JSON text itself: the field, or the items of a string array.
        let mut at = schema.pointer_mut(&format!("/properties/{field}"));
        while let Some(v) = at {
            if v["type"] == "array" {
                at = v.get_mut("items");
                continue;
            }
            if let Value::Object(o) = v {
                o.insert("contentMediaType".into(), json!("application/json"));
                o.insert("contentSchema".into(), content.clone());
            }
            break;
        }
        for p in payloads {
            hoist(schema, p);
        }
    }
}

/// Put `p`'s schema under `$defs/<name>` and its definitions under `$defs/<name>.<definition>`,
/// its `$ref`s rewritten to match.
fn hoist(schema: &mut Value, p: &Payload) {
    let Ok(Value::Object(mut root)) = serde_json::to_value((p.schema)()) else {
        return;
    };
    root.remove("$schema");
    let defs = match root.remove("$defs") {
        Some(Value::Object(d)) => d,
        _ => Map::new(),
    };
    let mut hoisted = Map::new();
    let mut body = Value::Object(root);
    rewrite_refs(&mut body, p.name);
    hoisted.insert(p.name.to_string(), body);
    for (name, mut def) in defs {
        rewrite_refs(&mut def, p.name);
        hoisted.insert(format!("{}.{name}", p.name), def);
    }
    if let Value::Object(o) = schema {
        if let Value::Object(d) = o
            .entry("$defs")
            .or_insert_with(|| Value::Object(Map::new()))
        {
            d.extend(hoisted);
        }
    }
}

fn rewrite_refs(v: &mut Value, payload: &str) {
    match v {
        Value::Object(o) => {
            for (k, x) in o.iter_mut() {
                match (k.as_str(), x) {
                    ("$ref", Value::String(r)) => {
                        if let Some(name) = r.strip_prefix("#/$defs/") {
                            *r = format!("#/$defs/{payload}.{name}");
                        } else if r == "#" {
                            *r = format!("#/$defs/{payload}");
                        }
                    }
                    (_, x) => rewrite_refs(x, payload),
                }
            }
        }
        Value::Array(a) => a.iter_mut().for_each(|x| rewrite_refs(x, payload)),
        _ => {}
    }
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

    /// Every `$ref` in `v` points at a definition of `doc`; how many there are.
    fn refs_resolve(doc: &Value, v: &Value) -> usize {
        match v {
            Value::Object(o) => o
                .iter()
                .map(|(k, x)| match (k.as_str(), x) {
                    ("$ref", Value::String(r)) => {
                        let target = r
                            .strip_prefix("#/$defs/")
                            .and_then(|name| doc["$defs"].get(name));
                        assert!(target.is_some(), "dangling $ref {r}");
                        1
                    }
                    (_, x) => refs_resolve(doc, x),
                })
                .sum(),
            Value::Array(a) => a.iter().map(|x| refs_resolve(doc, x)).sum(),
            _ => 0,
        }
    }

    fn json_schema_of(cat: &Catalog, name: &str) -> Value {
        let t = apprentice_lcmtypes::TYPES
            .iter()
            .find(|t| t.name == name)
            .unwrap();
        cat.by_fingerprint(t.fingerprint)
            .unwrap()
            .json_schema
            .clone()
            .unwrap()
    }

    #[test]
    fn payload_fields_carry_the_contract_schemas() {
        let cat = Catalog::new(apprentice_lcmtypes::TYPES).unwrap();
        // Every carrier is a string field (or string array) of a JSON copy type.
        for p in PAYLOADS {
            for c in p.carriers() {
                assert!(JSON_COPY_TYPES.contains(&c.lcm_type), "{}", c.lcm_type);
                let s = json_schema_of(&cat, c.lcm_type);
                let mut f = &s["properties"][c.field];
                while f["type"] == "array" {
                    f = &f["items"];
                }
                assert_eq!(f["type"], "string", "{}.{}", c.lcm_type, c.field);
                assert_eq!(f["contentMediaType"], "application/json");
            }
        }
        let req = json_schema_of(&cat, "apprentice.plan_request_t");
        assert_eq!(
            req["properties"]["request_json"]["contentSchema"],
            json!({"$ref": "#/$defs/plan_request"})
        );
        // The payload's own schema and definitions are there, its references rewritten to them.
        let contract = apprentice_contract::schema::payload("plan_request")
            .map(|p| serde_json::to_value((p.schema)()).unwrap())
            .unwrap();
        assert_eq!(
            req["$defs"]["plan_request"]["required"],
            contract["required"]
        );
        let mut pose = contract["$defs"]["Pose"].clone();
        rewrite_refs(&mut pose, "plan_request");
        assert_eq!(req["$defs"]["plan_request.Pose"], pose);
        assert!(refs_resolve(&req, &req) > 10);
        // The envelope stays as generated: header, robot, request_json, all required.
        assert_eq!(req["required"], json!(["header", "robot", "request_json"]));
        // A KB reply's items are any of the three KB payloads.
        let reply = json_schema_of(&cat, "apprentice.kb_reply_t");
        assert_eq!(
            reply["properties"]["items_json"]["items"]["contentSchema"]["anyOf"],
            json!([
                {"$ref": "#/$defs/demonstration"},
                {"$ref": "#/$defs/kb_entry"},
                {"$ref": "#/$defs/skill_model"}
            ])
        );
        assert!(refs_resolve(&reply, &reply) > 10);
        for n in [
            "apprentice.plan_t",
            "apprentice.kb_demo_t",
            "apprentice.kb_task_model_t",
        ] {
            let s = json_schema_of(&cat, n);
            assert!(refs_resolve(&s, &s) > 0, "{n}");
        }
        // Types without payload fields keep their generated schema byte for byte.
        let hb = apprentice_lcmtypes::TYPES
            .iter()
            .find(|t| t.name == "apprentice.heartbeat_t")
            .unwrap();
        assert_eq!(
            Some(
                json_schema_of(&cat, "apprentice.heartbeat_t")
                    .to_string()
                    .as_str()
            ),
            hb.json_schema
        );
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
