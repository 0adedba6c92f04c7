//! What tools that store or show messages need to know about a type beyond its Rust code, computed
//! once at generation time and emitted with it (`Message::LCM_SCHEMA`, `JSON_SCHEMA`,
//! `UTIME_FIRST`), so that no tool parses `.lcm` text at run time:
//!
//! - the MCAP `lcm` schema data: the type's `.lcm` file followed by the file of every type that
//!   file's structs use (transitively), each once, joined by [`SCHEMA_SEPARATOR`] (what MCAP
//!   readers need to decode the raw payloads);
//! - a JSON Schema (draft 2020-12) of the type's serde JSON form (objects with every member
//!   required, integers with their ranges, `number`/`null` for floats, fixed arrays with
//!   min/maxItems, nested structs inlined: generic viewers resolve no `$ref`s across documents);
//! - whether the encoding starts with an `int64_t utime` (then it is the message's publish time).

use crate::ast::{Dim, MemberType, Primitive, SourceFile, StructDef, TypeName};
use crate::Schema;
use serde_json::{json, Map, Value};
use std::collections::BTreeSet;

/// Separates the `.lcm` files concatenated in one schema text.
pub const SCHEMA_SEPARATOR: &str = "\n// ---- lcm source of a member type ----\n";

/// The schema text of the structs declared in `file`: the file, then the files of the types its
/// structs use. (An enum's schema text is its file alone.)
pub fn lcm_schema(schema: &Schema, file: &SourceFile) -> String {
    // The text carries the whole defining file, so it needs the member types of every struct in
    // that file, not only of one.
    let mut deps = BTreeSet::new();
    for s in &file.structs {
        collect_deps(schema, s, &mut deps);
    }
    let mut text = file.text.clone();
    let mut seen_files = vec![file.text.clone()];
    for d in &deps {
        if let Some(f) = schema.file_of(d) {
            if !seen_files.contains(&f.text) {
                text.push_str(SCHEMA_SEPARATOR);
                text.push_str(&f.text);
                seen_files.push(f.text.clone());
            }
        }
    }
    text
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

/// The first encoded field is an `int64_t utime`, directly or as the first member of a leading
/// nested struct (nested structs are encoded without their fingerprint, so it sits at byte 8).
pub fn starts_with_utime(schema: &Schema, def: &StructDef) -> bool {
    utime_first(schema, def, 0)
}

fn utime_first(schema: &Schema, def: &StructDef, depth: usize) -> bool {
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
            .is_some_and(|d| utime_first(schema, d, depth + 1)),
    }
}

/// The JSON Schema of a struct's serde form, titled with its `package.type`.
pub fn json_schema(schema: &Schema, def: &StructDef) -> Value {
    let mut v = struct_schema(schema, def, &mut Vec::new());
    if let Value::Object(m) = &mut v {
        m.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
        m.insert("title".into(), json!(def.name.full()));
    }
    v
}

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
            // The project's JSON convention (apprentice_lcm::json, which this generator does not
            // link): a non-finite float is one of these strings, never null.
            Primitive::Float | Primitive::Double => json!({"anyOf": [
                {"type": "number"},
                {"enum": ["NaN", "Infinity", "-Infinity"]}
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
    use super::*;

    const A: &str = "package p;\n// a position\nstruct a_t { int64_t utime; b_t b[2]; q.c_t c; }\nstruct b_t { double x; }\n";
    const Q: &str = "package q;\nstruct c_t {\n  // kind\n  int8_t k;\n}\nenum e_t { ONE }\n";

    fn schema() -> Schema {
        Schema::from_sources(&[("a.lcm", A), ("q.lcm", Q)]).unwrap()
    }

    #[test]
    fn schema_text_is_the_file_then_the_files_it_uses() {
        let s = schema();
        assert_eq!(
            lcm_schema(&s, &s.files[0]),
            format!("{A}{SCHEMA_SEPARATOR}{Q}")
        );
        // q's struct uses nothing outside its file.
        assert_eq!(lcm_schema(&s, &s.files[1]), Q);
    }

    #[test]
    fn utime_first_and_json_schema() {
        let s = schema();
        let a = s.find_struct("p.a_t").unwrap();
        let c = s.find_struct("q.c_t").unwrap();
        assert!(starts_with_utime(&s, a));
        assert!(!starts_with_utime(&s, c));
        let j = json_schema(&s, a);
        assert_eq!(j["title"], "p.a_t");
        assert_eq!(j["description"], "a position");
        assert_eq!(j["required"], json!(["utime", "b", "c"]));
        assert_eq!(j["properties"]["b"]["minItems"], 2);
        assert_eq!(
            j["properties"]["b"]["items"]["properties"]["x"],
            json!({"anyOf": [{"type": "number"}, {"enum": ["NaN", "Infinity", "-Infinity"]}]})
        );
        assert_eq!(
            j["properties"]["c"]["properties"]["k"],
            json!({"type": "integer", "minimum": -128, "maximum": 127, "description": "kind"})
        );
    }
}
