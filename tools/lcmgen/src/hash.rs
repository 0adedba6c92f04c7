//! Fingerprints exactly as lcm-gen computes them.
//!
//! The base hash of a struct folds, for every member in order, its name, its type name if the type
//! is primitive, its number of dimensions and, per dimension, the mode (0 = constant, 1 =
//! variable) and the size text. Each step is `v = ((v << 8) ^ (v >> 55)) + c` on a signed 64-bit
//! value (arithmetic shift; characters are signed `char`s as on x86). The wire fingerprint adds
//! the recursive fingerprints of member struct types (zero for a type already on the path, so
//! recursive types terminate) and rotates the sum left by one bit.

use crate::ast::{Dim, EnumDef, MemberType, StructDef};

fn hash_update(v: i64, c: i8) -> i64 {
    ((v << 8) ^ (v >> 55)).wrapping_add(c as i64)
}

fn hash_string_update(mut v: i64, s: &str) -> i64 {
    v = hash_update(v, s.len() as i8);
    for b in s.bytes() {
        v = hash_update(v, b as i8);
    }
    v
}

/// lcm-gen's `lcm_struct_hash`: the struct's own (non-recursive) hash.
pub fn struct_base_hash(def: &StructDef) -> u64 {
    let mut v: i64 = 0x12345678;
    for m in &def.members {
        v = hash_string_update(v, &m.name);
        if let MemberType::Primitive(p) = m.ty {
            v = hash_string_update(v, p.lcm_name());
        }
        v = hash_update(v, m.dims.len() as i8);
        for d in &m.dims {
            match d {
                Dim::Const { literal, .. } => {
                    v = hash_update(v, 0);
                    v = hash_string_update(v, literal);
                }
                Dim::Var { member } => {
                    v = hash_update(v, 1);
                    v = hash_string_update(v, member);
                }
            }
        }
    }
    v as u64
}

/// lcm-gen's `lcm_enum_hash`: depends only on the enum's short name.
pub fn enum_hash(def: &EnumDef) -> u64 {
    hash_string_update(0x87654321, &def.name.short) as u64
}

/// Rotate left by one bit, as the generated `_get_hash_recursive` functions do.
pub fn rotate(h: u64) -> u64 {
    h.rotate_left(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::parse_str;
    use std::path::Path;

    #[test]
    fn empty_struct_hash_is_seed() {
        let f = parse_str(Path::new("t.lcm"), "struct e {}").unwrap();
        assert_eq!(struct_base_hash(&f.structs[0]), 0x12345678);
    }

    #[test]
    fn hash_update_uses_arithmetic_shift_and_signed_chars() {
        // A negative accumulator must shift in ones, as C's >> on int64_t does here.
        assert_eq!(hash_update(-1, 0), ((-1i64 << 8) ^ -1));
        assert_eq!(hash_update(0, -56), -56);
        assert_eq!(hash_string_update(0, "a"), (1 << 8) + 97);
    }
}
