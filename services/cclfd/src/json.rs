//! Reading hand-checked JSON: every accessor knows the file and the field path it is at, so that a
//! fault is reported as `file: field `[12].robot.joints[3]`: expected a number`.

use std::path::{Path, PathBuf};

use serde_json::{Map, Value};

use crate::error::LoadError;

/// A JSON value with the file and field path it came from.
#[derive(Clone)]
pub(crate) struct At<'a> {
    pub path: &'a Path,
    pub field: String,
    pub value: &'a Value,
}

impl<'a> At<'a> {
    pub fn root(path: &'a Path, value: &'a Value) -> At<'a> {
        At {
            path,
            field: String::new(),
            value,
        }
    }

    pub fn err(&self, detail: impl Into<String>) -> LoadError {
        LoadError::Field {
            path: self.path.to_path_buf(),
            field: if self.field.is_empty() {
                "<root>".into()
            } else {
                self.field.clone()
            },
            detail: detail.into(),
        }
    }

    pub fn pathbuf(&self) -> PathBuf {
        self.path.to_path_buf()
    }

    pub fn object(&self) -> Result<&'a Map<String, Value>, LoadError> {
        self.value
            .as_object()
            .ok_or_else(|| self.err(format!("expected an object, found {}", kind(self.value))))
    }

    pub fn array(&self) -> Result<&'a Vec<Value>, LoadError> {
        self.value
            .as_array()
            .ok_or_else(|| self.err(format!("expected an array, found {}", kind(self.value))))
    }

    pub fn f64(&self) -> Result<f64, LoadError> {
        match self.value.as_f64() {
            Some(x) if x.is_finite() => Ok(x),
            _ => Err(self.err(format!("expected a number, found {}", kind(self.value)))),
        }
    }

    pub fn u32(&self) -> Result<u32, LoadError> {
        self.value
            .as_u64()
            .and_then(|x| u32::try_from(x).ok())
            .ok_or_else(|| {
                self.err(format!(
                    "expected a non-negative integer id, found {}",
                    kind(self.value)
                ))
            })
    }

    pub fn str(&self) -> Result<&'a str, LoadError> {
        self.value
            .as_str()
            .ok_or_else(|| self.err(format!("expected a string, found {}", kind(self.value))))
    }

    pub fn f64s(&self, n: Option<usize>) -> Result<Vec<f64>, LoadError> {
        let arr = self.array()?;
        if let Some(n) = n {
            if arr.len() != n {
                return Err(self.err(format!("expected {n} numbers, found {}", arr.len())));
            }
        }
        arr.iter()
            .enumerate()
            .map(|(i, v)| {
                At {
                    path: self.path,
                    field: format!("{}[{i}]", self.field),
                    value: v,
                }
                .f64()
            })
            .collect()
    }

    pub fn ids(&self) -> Result<Vec<u32>, LoadError> {
        self.array()?
            .iter()
            .enumerate()
            .map(|(i, v)| {
                At {
                    path: self.path,
                    field: format!("{}[{i}]", self.field),
                    value: v,
                }
                .u32()
            })
            .collect()
    }
}

/// Child field name: `parent.key` (or `key` at the root).
pub(crate) fn child(parent: &str, key: &str) -> String {
    if parent.is_empty() {
        key.to_string()
    } else {
        format!("{parent}.{key}")
    }
}

/// Refuses keys outside `allowed`.
pub(crate) fn only_keys(
    at: &At<'_>,
    obj: &Map<String, Value>,
    allowed: &[&str],
) -> Result<(), LoadError> {
    for k in obj.keys() {
        if !allowed.contains(&k.as_str()) {
            return Err(LoadError::UnknownField {
                path: at.pathbuf(),
                field: child(&at.field, k),
            });
        }
    }
    Ok(())
}

/// The value at `key` of `at` (an object), or a "missing" error naming the field.
pub(crate) fn get<'a>(
    at: &At<'a>,
    obj: &'a Map<String, Value>,
    key: &str,
) -> Result<At<'a>, LoadError> {
    let field = child(&at.field, key);
    match obj.get(key) {
        Some(value) => Ok(At {
            path: at.path,
            field,
            value,
        }),
        None => Err(LoadError::Field {
            path: at.pathbuf(),
            field,
            detail: "missing".into(),
        }),
    }
}

/// The value at `key`, if present and not null.
pub(crate) fn opt<'a>(at: &At<'a>, obj: &'a Map<String, Value>, key: &str) -> Option<At<'a>> {
    obj.get(key).filter(|v| !v.is_null()).map(|value| At {
        path: at.path,
        field: child(&at.field, key),
        value,
    })
}

/// Element `i` of an array value.
pub(crate) fn index<'a>(at: &At<'a>, i: usize, value: &'a Value) -> At<'a> {
    At {
        path: at.path,
        field: format!("{}[{i}]", at.field),
        value,
    }
}

pub(crate) fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

pub(crate) fn parse_file(path: &Path) -> Result<Value, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_text(path, &text)
}

pub(crate) fn parse_text(path: &Path, text: &str) -> Result<Value, LoadError> {
    serde_json::from_str(text).map_err(|e| LoadError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}
