#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The flat in-memory `PpcaModel` reads the nested JSON a model was stored in before it was flat
//! (`tests/data/ppca_model_nested.json`: written by `apprentice ppca learn --points 12
//! --components 2` of the nested model, 4 demonstrations) and writes it back byte for byte.

use apprentice_contract::{ContractError, PpcaModelRows, SkillModel};

const NESTED: &str = include_str!("data/ppca_model_nested.json");

#[test]
fn a_stored_nested_model_reads_flat_and_writes_back_byte_for_byte() {
    let m = SkillModel::from_json(NESTED).unwrap().into_ppca().unwrap();
    assert_eq!(m.validate(), Ok(()));
    assert_eq!(
        (m.name.as_str(), m.dim(), m.points(), m.components()),
        ("transfer", 3, 12, 2)
    );
    assert_eq!(m.demos, 4);
    assert_eq!(m.mean().len(), 36);
    assert_eq!(m.basis().len(), 72);
    // the first demonstrated point, as the file has it, and its place in the flat array
    assert_eq!(m.mean_point(0), &[0.4, -0.2, 0.3]);
    assert_eq!(m.eval(0.0, &[0.0, 0.0]), vec![0.4, -0.2, 0.3]);
    // basis[1][11] (the file's nested row) is W(s_11)'s column 1 at (1 · 12 + 11) · 3
    let v: serde_json::Value = serde_json::from_str(NESTED).unwrap();
    let row: Vec<f64> = serde_json::from_value(v["basis"][1][11].clone()).unwrap();
    assert_eq!(m.basis_point(1, 11), row.as_slice());
    assert_eq!(&m.basis()[69..72], row.as_slice());
    let rows: PpcaModelRows = serde_json::from_value({
        let mut v = v.clone();
        v.as_object_mut().unwrap().remove("family");
        v
    })
    .unwrap();
    assert_eq!(PpcaModelRows::from(&m), rows);
    // written back: the same bytes
    let text = serde_json::to_string(&SkillModel::Ppca(m)).unwrap();
    assert_eq!(text.as_bytes(), NESTED.as_bytes());
}

#[test]
fn a_model_of_ragged_rows_is_refused_naming_the_field() {
    let mut v: serde_json::Value = serde_json::from_str(NESTED).unwrap();
    v["basis"][0].as_array_mut().unwrap().pop();
    match SkillModel::from_value(v.clone()) {
        Err(ContractError::InvalidModel { model, message }) => {
            assert_eq!(
                (model.as_str(), message.as_str()),
                ("transfer", "basis[0]: has 11 points, mean has 12")
            );
        }
        other => panic!("{other:?}"),
    }
    let mut v: serde_json::Value = serde_json::from_str(NESTED).unwrap();
    v["mean"][4].as_array_mut().unwrap().push(0.0.into());
    match SkillModel::from_value(v) {
        Err(ContractError::InvalidModel { message, .. }) => {
            assert_eq!(message, "mean[4]: has 4 values, dim is 3");
        }
        other => panic!("{other:?}"),
    }
    // an unknown field is still a JSON error
    let mut v: serde_json::Value = serde_json::from_str(NESTED).unwrap();
    v["extra"] = 1.into();
    assert!(matches!(
        SkillModel::from_value(v),
        Err(ContractError::Json { .. })
    ));
}
