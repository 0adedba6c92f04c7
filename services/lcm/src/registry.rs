//! A table of message types known at run time, so that tools (spy, pub, the logger) can turn any
//! known message into JSON and back, in the convention of [`crate::json`] (non-finite floats as strings). Generated code builds the table (`apprentice_lcmtypes::TYPES`).

use crate::codec::{DecodeError, EncodeError, Message};
use serde::{de::DeserializeOwned, Serialize};

#[derive(Debug, thiserror::Error)]
pub enum JsonError {
    #[error(transparent)]
    Decode(#[from] DecodeError),
    #[error(transparent)]
    Encode(#[from] EncodeError),
    /// The text carries serde_json's message (and is not also a `source`, so that a chain of
    /// causes does not print it twice).
    #[error("the JSON does not fit {type_name}: {reason}")]
    Json {
        type_name: &'static str,
        reason: String,
    },
}

/// What tools need to know about one message type.
#[derive(Clone, Copy)]
pub struct TypeInfo {
    pub name: &'static str,
    pub fingerprint: u64,
    pub source: &'static str,
    /// [`Message::LCM_SCHEMA`]: the `.lcm` text an MCAP `lcm` schema record carries.
    pub lcm_schema: &'static str,
    /// [`Message::JSON_SCHEMA`]: the JSON Schema of the JSON form (structs).
    pub json_schema: Option<&'static str>,
    /// [`Message::UTIME_FIRST`].
    pub utime_first: bool,
    /// Decode wire bytes (fingerprint included) to JSON.
    pub decode_json: fn(&[u8]) -> Result<serde_json::Value, JsonError>,
    /// Encode JSON (fields may be omitted: they take their defaults) to wire bytes.
    pub encode_json: fn(serde_json::Value) -> Result<Vec<u8>, JsonError>,
}

impl std::fmt::Debug for TypeInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "TypeInfo({} {:#018x})", self.name, self.fingerprint)
    }
}

fn decode_json<T: Message + Serialize>(buf: &[u8]) -> Result<serde_json::Value, JsonError> {
    let m = T::decode(buf)?;
    crate::json::to_value(&m).map_err(|e| JsonError::Json {
        type_name: T::TYPE_NAME,
        reason: e.to_string(),
    })
}

fn encode_json<T: Message + DeserializeOwned>(v: serde_json::Value) -> Result<Vec<u8>, JsonError> {
    let m: T = crate::json::from_value(v).map_err(|e| JsonError::Json {
        type_name: T::TYPE_NAME,
        reason: e.to_string(),
    })?;
    Ok(m.encode()?)
}

impl TypeInfo {
    pub const fn of<T: Message + Serialize + DeserializeOwned>() -> TypeInfo {
        TypeInfo {
            name: T::TYPE_NAME,
            fingerprint: T::FINGERPRINT,
            source: T::SOURCE,
            lcm_schema: T::LCM_SCHEMA,
            json_schema: T::JSON_SCHEMA,
            utime_first: T::UTIME_FIRST,
            decode_json: decode_json::<T>,
            encode_json: encode_json::<T>,
        }
    }
}

/// The type whose fingerprint the first 8 bytes of `payload` carry.
pub fn by_payload<'a>(types: &'a [TypeInfo], payload: &[u8]) -> Option<&'a TypeInfo> {
    let fp = u64::from_be_bytes(payload.get(..8)?.try_into().ok()?);
    types.iter().find(|t| t.fingerprint == fp)
}

/// Look a type up by `package.type` (or by the short name if that is unambiguous).
pub fn by_name<'a>(types: &'a [TypeInfo], name: &str) -> Option<&'a TypeInfo> {
    if let Some(t) = types.iter().find(|t| t.name == name) {
        return Some(t);
    }
    let mut short = types
        .iter()
        .filter(|t| t.name.rsplit('.').next() == Some(name));
    match (short.next(), short.next()) {
        (Some(t), None) => Some(t),
        _ => None,
    }
}
