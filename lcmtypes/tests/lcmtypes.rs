#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may unwrap
//! Every generated type: fingerprints equal lcm-gen's, random values round-trip, bad input is
//! rejected with the right error, and the committed code matches the generator's output.

use apprentice_lcm::{registry, DecodeError, EncodeError, Message};
use apprentice_lcmgen::{sample, Schema};
use apprentice_lcmtypes::TYPES;
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The .lcm files, relative to the repository root, in the order the regenerate script uses.
fn lcm_files() -> Vec<PathBuf> {
    apprentice_lcmgen::find_lcm_files(&root().join("lcmtypes/lcm"))
        .unwrap()
        .into_iter()
        .map(|p| p.strip_prefix(root()).unwrap().to_path_buf())
        .collect()
}

fn schema() -> Schema {
    std::env::set_current_dir(root()).unwrap();
    Schema::from_paths(&lcm_files()).unwrap()
}

#[test]
fn fingerprints_equal_lcm_gen_python_output() {
    let golden =
        std::fs::read_to_string(root().join("lcmtypes/tests/lcm-gen-fingerprints.txt")).unwrap();
    let mut ours: Vec<String> = schema()
        .fingerprints()
        .iter()
        .map(|(n, f)| format!("{n} {f:#018x}"))
        .collect();
    ours.sort();
    let mut want: Vec<String> = golden.lines().map(str::to_string).collect();
    want.sort();
    assert_eq!(ours, want);
    for t in TYPES {
        assert!(
            want.contains(&format!("{} {:#018x}", t.name, t.fingerprint)),
            "{}",
            t.name
        );
    }
}

#[test]
fn committed_code_matches_generator() {
    let s = schema();
    let gen = apprentice_lcmgen::emit_rust::generate(&s, "apprentice_lcm");
    for f in gen {
        let on_disk = std::fs::read_to_string(root().join("lcmtypes/src/gen").join(&f.path))
            .unwrap_or_default();
        assert!(
            on_disk == f.contents,
            "lcmtypes/src/gen/{} is stale: run tools/regen-lcmtypes.sh",
            f.path
        );
    }
}

#[test]
fn random_values_round_trip_and_bad_input_is_rejected() {
    let s = schema();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for t in TYPES {
        let name = s
            .structs()
            .map(|x| x.name.clone())
            .find(|n| n.full() == t.name)
            .unwrap();
        for _ in 0..40 {
            let v = sample::random_value(&s, &name, &mut rng, 4, 3);
            let bytes =
                (t.encode_json)(v.clone()).unwrap_or_else(|e| panic!("{}: {e} for {v}", t.name));
            assert_eq!(&bytes[..8], &t.fingerprint.to_be_bytes());
            assert_eq!((t.decode_json)(&bytes).unwrap(), v, "{}", t.name);
            // Cut anywhere: truncated (never a panic, never success unless nothing was cut).
            let cut = rng.gen_range(0..bytes.len());
            match (t.decode_json)(&bytes[..cut]) {
                Err(registry::JsonError::Decode(DecodeError::Truncated { .. })) => {}
                Err(registry::JsonError::Decode(DecodeError::BadString { .. })) => {}
                other => panic!("{} cut at {cut}/{}: {other:?}", t.name, bytes.len()),
            }
            let mut trailing = bytes.clone();
            trailing.push(0);
            assert!(matches!(
                (t.decode_json)(&trailing),
                Err(registry::JsonError::Decode(DecodeError::TrailingBytes {
                    count: 1,
                    ..
                }))
            ));
            let mut wrong = bytes.clone();
            wrong[7] ^= 1;
            assert!(matches!(
                (t.decode_json)(&wrong),
                Err(registry::JsonError::Decode(
                    DecodeError::WrongFingerprint { .. }
                ))
            ));
        }
    }
}

#[test]
fn dimension_disagreeing_with_array_length_is_an_encode_error() {
    use apprentice_lcmtypes::bot_core::{image_t, vector_3d_t};
    use apprentice_lcmtypes::conformance::arrays_t;
    let img = image_t {
        size: 3,
        data: vec![1, 2],
        ..Default::default()
    };
    assert_eq!(
        img.encode(),
        Err(EncodeError::DimensionMismatch {
            type_name: "bot_core.image_t",
            field: "data",
            dimension: "size",
            declared: 3,
            actual: 2
        })
    );
    // Fixed dimensions are checked too, and defaults are already the right size.
    let mut a = arrays_t::default();
    assert_eq!(a.fixed.len(), 4);
    assert_eq!(a.named.len(), arrays_t::ROWS as usize);
    assert!(a.encode().is_ok());
    a.fixed.pop();
    assert!(matches!(
        a.encode(),
        Err(EncodeError::DimensionMismatch {
            field: "fixed",
            declared: 4,
            actual: 3,
            ..
        })
    ));
    let mut a = arrays_t {
        rows: 1,
        cols: 2,
        ..Default::default()
    };
    a.grid = vec![vec![1, 2, 3]];
    assert!(matches!(
        a.encode(),
        Err(EncodeError::DimensionMismatch {
            field: "grid",
            dimension: "cols",
            declared: 2,
            actual: 3,
            ..
        })
    ));
    let v = vector_3d_t {
        x: 1.0,
        y: -2.0,
        z: 0.5,
    };
    assert_eq!(vector_3d_t::decode(&v.encode().unwrap()).unwrap(), v);
}

#[test]
fn lying_size_field_does_not_allocate_or_panic() {
    use apprentice_lcmtypes::bot_core::image_t;
    let mut bytes = image_t::default().encode().unwrap();
    // size field (after utime, width, height, row_stride, pixelformat) = i32::MAX
    let at = 8 + 8 + 4 * 4;
    bytes[at..at + 4].copy_from_slice(&i32::MAX.to_be_bytes());
    assert!(matches!(
        image_t::decode(&bytes),
        Err(DecodeError::Truncated { .. })
    ));
    bytes[at..at + 4].copy_from_slice(&(-1i32).to_be_bytes());
    assert!(matches!(
        image_t::decode(&bytes),
        Err(DecodeError::NegativeLength {
            field: "data",
            value: -1,
            ..
        })
    ));
}

#[test]
fn constants_are_generated() {
    use apprentice_lcmtypes::bot_core::image_t;
    use apprentice_lcmtypes::conformance::arrays_t;
    assert_eq!(image_t::PIXEL_FORMAT_GRAY, 1497715271);
    assert_eq!(image_t::PIXEL_FORMAT_INVALID, -2);
    assert_eq!(arrays_t::BIG, i64::MAX);
    assert_eq!(arrays_t::COLS, 2);
    assert_eq!(arrays_t::TINY, -1.5e-7);
    assert_eq!(arrays_t::F, 2.5f32);
}

#[test]
fn every_schema_text_reparses_to_its_fingerprint() {
    use apprentice_lcmgen::schema_data::SCHEMA_SEPARATOR;
    for t in TYPES {
        assert!(t.lcm_schema.starts_with(t.source), "{}", t.name);
        let named: Vec<(String, &str)> = t
            .lcm_schema
            .split(SCHEMA_SEPARATOR)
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
fn json_schemas_name_every_member_of_the_json_form() {
    let mut structs = 0;
    for t in TYPES {
        let Some(text) = t.json_schema else {
            continue;
        };
        structs += 1;
        let schema: serde_json::Value = serde_json::from_str(text).unwrap();
        assert_eq!(schema["title"], t.name);
        assert_eq!(
            schema["$schema"],
            "https://json-schema.org/draft/2020-12/schema"
        );
        // The JSON form of a default value has exactly the required keys.
        let v = (t.encode_json)(serde_json::json!({})).unwrap();
        let json = (t.decode_json)(&v).unwrap();
        let mut keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let mut required: Vec<&str> = schema["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|k| k.as_str().unwrap())
            .collect();
        keys.sort_unstable();
        required.sort_unstable();
        assert_eq!(keys, required, "{}", t.name);
    }
    // Every struct carries one (enums none).
    assert_eq!(structs, schema().structs().count());
}
