//! Random message values as JSON, following a schema: used by round-trip and interop tests (the
//! same JSON is encoded by the generated Rust and by lcm-gen's Python, and the bytes compared).

use crate::ast::*;
use crate::Schema;
use rand::Rng;
use serde_json::{json, Map, Value};

/// A random value of struct `name`. Variable dimensions get 0..=`max_len` elements; recursion
/// stops (empty arrays) below `depth` levels of nesting.
pub fn random_value<R: Rng>(
    schema: &Schema,
    name: &TypeName,
    rng: &mut R,
    max_len: i64,
    depth: u32,
) -> Value {
    if schema.find_enum(&name.full()).is_some() {
        return json!(rng.gen_range(-5..5));
    }
    let Some(s) = schema.find_struct(&name.full()) else {
        return Value::Null;
    };
    let dim_members: Vec<&str> = s
        .members
        .iter()
        .flat_map(|m| m.dims.iter())
        .filter_map(|d| match d {
            Dim::Var { member } => Some(member.as_str()),
            Dim::Const { .. } => None,
        })
        .collect();
    let mut obj = Map::new();
    let mut sizes: Vec<(String, i64)> = Vec::new();
    for m in &s.members {
        let v = if dim_members.contains(&m.name.as_str()) {
            let n = if depth == 0 {
                0
            } else {
                rng.gen_range(0..=max_len)
            };
            sizes.push((m.name.clone(), n));
            json!(n)
        } else {
            array(schema, m, &m.dims, &sizes, rng, max_len, depth)
        };
        obj.insert(m.name.clone(), v);
    }
    Value::Object(obj)
}

fn array<R: Rng>(
    schema: &Schema,
    m: &Member,
    dims: &[Dim],
    sizes: &[(String, i64)],
    rng: &mut R,
    max_len: i64,
    depth: u32,
) -> Value {
    match dims.split_first() {
        None => scalar(schema, &m.ty, rng, max_len, depth),
        Some((d, rest)) => {
            let n = match d {
                Dim::Const { size, .. } => *size as i64,
                Dim::Var { member } => sizes
                    .iter()
                    .find(|(k, _)| k == member)
                    .map_or(0, |(_, v)| *v),
            };
            Value::Array(
                (0..n)
                    .map(|_| array(schema, m, rest, sizes, rng, max_len, depth))
                    .collect(),
            )
        }
    }
}

fn scalar<R: Rng>(
    schema: &Schema,
    ty: &MemberType,
    rng: &mut R,
    max_len: i64,
    depth: u32,
) -> Value {
    match ty {
        MemberType::Primitive(p) => match p {
            Primitive::Int8 => json!(rng.gen::<i8>()),
            Primitive::Int16 => json!(rng.gen::<i16>()),
            Primitive::Int32 => json!(rng.gen::<i32>()),
            Primitive::Int64 => json!(rng.gen::<i64>()),
            Primitive::Byte => json!(rng.gen::<u8>()),
            // Finite values only: JSON has no NaN. f32 values are exactly representable.
            Primitive::Float => json!((rng.gen::<f32>() - 0.5) * 1e6),
            Primitive::Double => json!((rng.gen::<f64>() - 0.5) * 1e12),
            Primitive::Boolean => json!(rng.gen::<bool>()),
            Primitive::String => {
                let n = rng.gen_range(0..12);
                let s: String = (0..n).map(|_| rng.gen_range(b' '..=b'~') as char).collect();
                json!(s)
            }
        },
        MemberType::Named(t) => random_value(schema, t, rng, max_len, depth.saturating_sub(1)),
    }
}
