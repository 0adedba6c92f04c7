//! What the log needs to know about every LCM type: the MCAP schema text (`.lcm` source of the
//! type and of every type it uses), a JSON schema derived from the same parsed definition, and
//! whether the payload starts with a `utime` (then that is the message's publish time).

use apprentice_lcm::json;
use apprentice_lcm::registry::TypeInfo;
use apprentice_lcmgen::ast::{Dim, MemberType, Primitive, StructDef, TypeName};
use apprentice_lcmgen::Schema;
use serde_json::{json, Map, Value};
use std::collections::{BTreeSet, HashMap};

/// Separates the `.lcm` files concatenated in one MCAP schema record: the type's own file
/// first, then the file of every type its file uses (transitively), each once.
pub const SOURCE_SEPARATOR: &str = "\n// ---- lcm source of a member type ----\n";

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
    #[error("the .lcm source of {type_name} does not parse: {source}")]
    Parse {
        type_name: &'static str,
        #[source]
        source: apprentice_lcmgen::Error,
    },
    #[error("{type_name}: its .lcm source does not declare it")]
    Missing { type_name: &'static str },
}

/// One known LCM type, ready to be written as an MCAP schema.
#[derive(Debug, Clone)]
pub struct LoggedType {
    pub info: TypeInfo,
    /// MCAP schema data (encoding `lcm`): `.lcm` sources joined by [`SOURCE_SEPARATOR`].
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
        // Parse each distinct source file once, all together so that member types resolve.
        let mut sources: Vec<&'static str> = Vec::new();
        for t in types {
            if !sources.contains(&t.source) {
                sources.push(t.source);
            }
        }
        let named: Vec<(String, &str)> = sources
            .iter()
            .enumerate()
            .map(|(i, s)| (format!("source{i}.lcm"), *s))
            .collect();
        let refs: Vec<(&str, &str)> = named.iter().map(|(n, s)| (n.as_str(), *s)).collect();
        let schema = match Schema::from_sources(&refs) {
            Ok(s) => s,
            Err(source) => {
                return Err(SchemaError::Parse {
                    type_name: types.first().map_or("(none)", |t| t.name),
                    source,
                })
            }
        };
        let mut by_fingerprint = HashMap::new();
        for t in types {
            let lt = logged_type(&schema, t)?;
            by_fingerprint.insert(t.fingerprint, lt);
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

fn logged_type(schema: &Schema, t: &TypeInfo) -> Result<LoggedType, SchemaError> {
    let Some(def) = schema.find_struct(t.name) else {
        if schema.find_enum(t.name).is_some() {
            return Ok(LoggedType {
                info: *t,
                lcm_schema: t.source.to_string(),
                json_schema: None,
                utime_first: false,
            });
        }
        return Err(SchemaError::Missing { type_name: t.name });
    };
    // The schema carries the whole defining file, so it needs the member types of every struct
    // in that file, not only of this one.
    let mut deps = BTreeSet::new();
    match schema.file_of(&def.name) {
        Some(f) => f
            .structs
            .iter()
            .for_each(|s| collect_deps(schema, s, &mut deps)),
        None => collect_deps(schema, def, &mut deps),
    }
    let mut text = t.source.to_string();
    let mut seen_files = vec![t.source.to_string()];
    for d in &deps {
        if let Some(f) = schema.files.iter().find(|f| {
            f.structs.iter().any(|s| &s.name == d) || f.enums.iter().any(|e| &e.name == d)
        }) {
            if !seen_files.contains(&f.text) {
                text.push_str(SOURCE_SEPARATOR);
                text.push_str(&f.text);
                seen_files.push(f.text.clone());
            }
        }
    }
    let json_schema = JSON_COPY_TYPES.contains(&t.name).then(|| {
        let mut v = struct_schema(schema, def, &mut Vec::new());
        if let Value::Object(m) = &mut v {
            m.insert(
                "$schema".into(),
                json!("https://json-schema.org/draft/2020-12/schema"),
            );
            m.insert("title".into(), json!(t.name));
        }
        v
    });
    let utime_first = starts_with_utime(schema, def, 0);
    Ok(LoggedType {
        info: *t,
        lcm_schema: text,
        json_schema,
        utime_first,
    })
}

/// The first encoded field is an `int64_t utime`, directly or as the first member of a leading
/// nested struct (nested structs are encoded without their fingerprint, so it sits at byte 8).
fn starts_with_utime(schema: &Schema, def: &StructDef, depth: usize) -> bool {
    let Some(m) = def.members.first() else {
        return false;
    };
    if !m.dims.is_empty() || depth > 8 {
        return false;
    }
    match &m.ty {
        MemberType::Primitive(Primitive::Int64) => m.name == "utime",
        MemberType::Primitive(_) => false,
        MemberType::Named(n) => schema
            .find_struct(&n.full())
            .is_some_and(|d| starts_with_utime(schema, d, depth + 1)),
    }
}

fn collect_deps(schema: &Schema, def: &StructDef, out: &mut BTreeSet<TypeName>) {
    for m in &def.members {
        if let MemberType::Named(n) = &m.ty {
            if out.insert(n.clone()) {
                if let Some(d) = schema.find_struct(&n.full()) {
                    collect_deps(schema, d, out);
                }
            }
        }
    }
}

/// The JSON schema of a struct's serde form (nested structs inlined: generic viewers resolve
/// no `$ref`s across documents).
fn struct_schema(schema: &Schema, def: &StructDef, parents: &mut Vec<TypeName>) -> Value {
    parents.push(def.name.clone());
    let mut props = Map::new();
    let mut required = Vec::new();
    for m in &def.members {
        let mut v = member_schema(schema, &m.ty, parents);
        for d in m.dims.iter().rev() {
            let mut arr = Map::new();
            arr.insert("type".into(), json!("array"));
            arr.insert("items".into(), v);
            if let Dim::Const { size, .. } = d {
                arr.insert("minItems".into(), json!(size));
                arr.insert("maxItems".into(), json!(size));
            }
            v = Value::Object(arr);
        }
        if let (Some(c), Value::Object(o)) = (&m.comment, &mut v) {
            o.insert("description".into(), json!(c.trim()));
        }
        props.insert(m.name.clone(), v);
        required.push(json!(m.name));
    }
    parents.pop();
    let mut out = Map::new();
    out.insert("type".into(), json!("object"));
    out.insert("properties".into(), Value::Object(props));
    out.insert("required".into(), Value::Array(required));
    if let Some(c) = &def.comment {
        out.insert("description".into(), json!(c.trim()));
    }
    Value::Object(out)
}

fn member_schema(schema: &Schema, ty: &MemberType, parents: &mut Vec<TypeName>) -> Value {
    match ty {
        MemberType::Primitive(p) => match p {
            Primitive::Int8 => json!({"type": "integer", "minimum": -128, "maximum": 127}),
            Primitive::Int16 => json!({"type": "integer", "minimum": -32768, "maximum": 32767}),
            Primitive::Int32 => {
                json!({"type": "integer", "minimum": i32::MIN, "maximum": i32::MAX})
            }
            Primitive::Int64 => json!({"type": "integer"}),
            Primitive::Byte => json!({"type": "integer", "minimum": 0, "maximum": 255}),
            // The project's JSON convention (apprentice_lcm::json): non-finite floats as strings.
            Primitive::Float | Primitive::Double => json!({"anyOf": [
                {"type": "number"},
                {"enum": [json::NAN, json::INFINITY, json::NEG_INFINITY]}
            ]}),
            Primitive::String => json!({"type": "string"}),
            Primitive::Boolean => json!({"type": "boolean"}),
        },
        MemberType::Named(n) => {
            if parents.contains(n) {
                // A recursive type: do not expand again.
                return json!({"type": "object"});
            }
            if let Some(d) = schema.find_struct(&n.full()) {
                struct_schema(schema, d, parents)
            } else {
                json!({"type": "integer", "description": format!("enum {}", n.full())})
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn every_project_type_has_a_schema_that_reparses_to_its_fingerprint() {
        let cat = Catalog::new(apprentice_lcmtypes::TYPES).unwrap();
        assert_eq!(cat.len(), apprentice_lcmtypes::TYPES.len());
        for t in apprentice_lcmtypes::TYPES {
            let lt = cat.by_fingerprint(t.fingerprint).unwrap();
            let named: Vec<(String, &str)> = lt
                .lcm_schema
                .split(SOURCE_SEPARATOR)
                .enumerate()
                .map(|(i, s)| (format!("p{i}.lcm"), s))
                .collect();
            let refs: Vec<(&str, &str)> = named.iter().map(|(n, s)| (n.as_str(), *s)).collect();
            let s = Schema::from_sources(&refs).unwrap();
            let found = s
                .fingerprints()
                .into_iter()
                .find(|(n, _)| n == t.name)
                .unwrap();
            assert_eq!(found.1, t.fingerprint, "{}", t.name);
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
