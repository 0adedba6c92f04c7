//! The project's JSON convention for messages: what `apprentice lcm spy` prints, what `lcm pub`
//! reads, the logger's JSON copies.
//!
//! JSON has no NaN or infinities, and serde_json writes them as `null`, which loses the value.
//! Here a non-finite float is the string `"NaN"`, `"Infinity"` or `"-Infinity"` (the spelling of
//! JavaScript's `String(x)`, Python's `json` module and protobuf's JSON mapping), in both
//! directions; a float field also accepts a number. A number outside the range of a 32-bit
//! `float` field is an error instead of silently becoming an infinity.
//!
//! serde has no hook for this, so [`to_value`] wraps the serializer and [`from_value`] is a
//! deserializer over `serde_json::Value` that knows the convention; everything else is
//! serde_json's.

use serde::de::{self, DeserializeOwned, Visitor};
use serde::ser::{self, Serialize};
use serde_json::{Map, Value};

pub const NAN: &str = "NaN";
pub const INFINITY: &str = "Infinity";
pub const NEG_INFINITY: &str = "-Infinity";

/// The string a non-finite float is written as, `None` for a finite one.
pub fn non_finite_name(v: f64) -> Option<&'static str> {
    if v.is_nan() {
        Some(NAN)
    } else if v == f64::INFINITY {
        Some(INFINITY)
    } else if v == f64::NEG_INFINITY {
        Some(NEG_INFINITY)
    } else {
        None
    }
}

/// The float a convention string stands for.
pub fn non_finite_value(s: &str) -> Option<f64> {
    match s {
        NAN => Some(f64::NAN),
        INFINITY => Some(f64::INFINITY),
        NEG_INFINITY => Some(f64::NEG_INFINITY),
        _ => None,
    }
}

/// `value` as JSON, non-finite floats as strings.
pub fn to_value<T: Serialize + ?Sized>(value: &T) -> Result<Value, serde_json::Error> {
    serde_json::to_value(NonFinite(value))
}

/// A `T` from JSON written in the convention (numbers or the three strings in float fields;
/// numbers beyond `f32::MAX` in a `float` field are refused).
pub fn from_value<T: DeserializeOwned>(value: Value) -> Result<T, serde_json::Error> {
    T::deserialize(In(value))
}

/// Serializes the wrapped value with non-finite floats as strings.
pub struct NonFinite<'a, T: ?Sized>(pub &'a T);

impl<T: Serialize + ?Sized> Serialize for NonFinite<'_, T> {
    fn serialize<S: ser::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(Ser(s))
    }
}

struct Ser<S>(S);
struct Compound<C>(C);

macro_rules! forward_ser {
    ($($m:ident($t:ty)),*) => {
        $(fn $m(self, v: $t) -> Result<S::Ok, S::Error> { self.0.$m(v) })*
    };
}

impl<S: ser::Serializer> ser::Serializer for Ser<S> {
    type Ok = S::Ok;
    type Error = S::Error;
    type SerializeSeq = Compound<S::SerializeSeq>;
    type SerializeTuple = Compound<S::SerializeTuple>;
    type SerializeTupleStruct = Compound<S::SerializeTupleStruct>;
    type SerializeTupleVariant = Compound<S::SerializeTupleVariant>;
    type SerializeMap = Compound<S::SerializeMap>;
    type SerializeStruct = Compound<S::SerializeStruct>;
    type SerializeStructVariant = Compound<S::SerializeStructVariant>;

    forward_ser!(
        serialize_bool(bool),
        serialize_i8(i8),
        serialize_i16(i16),
        serialize_i32(i32),
        serialize_i64(i64),
        serialize_u8(u8),
        serialize_u16(u16),
        serialize_u32(u32),
        serialize_u64(u64),
        serialize_char(char),
        serialize_str(&str),
        serialize_bytes(&[u8]),
        serialize_unit_struct(&'static str)
    );

    fn serialize_f32(self, v: f32) -> Result<S::Ok, S::Error> {
        match non_finite_name(f64::from(v)) {
            Some(name) => self.0.serialize_str(name),
            None => self.0.serialize_f32(v),
        }
    }
    fn serialize_f64(self, v: f64) -> Result<S::Ok, S::Error> {
        match non_finite_name(v) {
            Some(name) => self.0.serialize_str(name),
            None => self.0.serialize_f64(v),
        }
    }
    fn serialize_none(self) -> Result<S::Ok, S::Error> {
        self.0.serialize_none()
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<S::Ok, S::Error> {
        self.0.serialize_some(&NonFinite(v))
    }
    fn serialize_unit(self) -> Result<S::Ok, S::Error> {
        self.0.serialize_unit()
    }
    fn serialize_unit_variant(
        self,
        name: &'static str,
        index: u32,
        variant: &'static str,
    ) -> Result<S::Ok, S::Error> {
        self.0.serialize_unit_variant(name, index, variant)
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        name: &'static str,
        v: &T,
    ) -> Result<S::Ok, S::Error> {
        self.0.serialize_newtype_struct(name, &NonFinite(v))
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        name: &'static str,
        index: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<S::Ok, S::Error> {
        self.0
            .serialize_newtype_variant(name, index, variant, &NonFinite(v))
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<Self::SerializeSeq, S::Error> {
        self.0.serialize_seq(len).map(Compound)
    }
    fn serialize_tuple(self, len: usize) -> Result<Self::SerializeTuple, S::Error> {
        self.0.serialize_tuple(len).map(Compound)
    }
    fn serialize_tuple_struct(
        self,
        name: &'static str,
        len: usize,
    ) -> Result<Self::SerializeTupleStruct, S::Error> {
        self.0.serialize_tuple_struct(name, len).map(Compound)
    }
    fn serialize_tuple_variant(
        self,
        name: &'static str,
        index: u32,
        variant: &'static str,
        len: usize,
    ) -> Result<Self::SerializeTupleVariant, S::Error> {
        self.0
            .serialize_tuple_variant(name, index, variant, len)
            .map(Compound)
    }
    fn serialize_map(self, len: Option<usize>) -> Result<Self::SerializeMap, S::Error> {
        self.0.serialize_map(len).map(Compound)
    }
    fn serialize_struct(
        self,
        name: &'static str,
        len: usize,
    ) -> Result<Self::SerializeStruct, S::Error> {
        self.0.serialize_struct(name, len).map(Compound)
    }
    fn serialize_struct_variant(
        self,
        name: &'static str,
        index: u32,
        variant: &'static str,
        len: usize,
    ) -> Result<Self::SerializeStructVariant, S::Error> {
        self.0
            .serialize_struct_variant(name, index, variant, len)
            .map(Compound)
    }
}

macro_rules! compound {
    ($tr:ident, $m:ident) => {
        impl<C: ser::$tr> ser::$tr for Compound<C> {
            type Ok = C::Ok;
            type Error = C::Error;
            fn $m<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), C::Error> {
                self.0.$m(&NonFinite(v))
            }
            fn end(self) -> Result<C::Ok, C::Error> {
                self.0.end()
            }
        }
    };
    ($tr:ident, $m:ident, field) => {
        impl<C: ser::$tr> ser::$tr for Compound<C> {
            type Ok = C::Ok;
            type Error = C::Error;
            fn $m<T: Serialize + ?Sized>(
                &mut self,
                key: &'static str,
                v: &T,
            ) -> Result<(), C::Error> {
                self.0.$m(key, &NonFinite(v))
            }
            fn end(self) -> Result<C::Ok, C::Error> {
                self.0.end()
            }
        }
    };
}

compound!(SerializeSeq, serialize_element);
compound!(SerializeTuple, serialize_element);
compound!(SerializeTupleStruct, serialize_field);
compound!(SerializeTupleVariant, serialize_field);
compound!(SerializeStruct, serialize_field, field);
compound!(SerializeStructVariant, serialize_field, field);

impl<C: ser::SerializeMap> ser::SerializeMap for Compound<C> {
    type Ok = C::Ok;
    type Error = C::Error;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, k: &T) -> Result<(), C::Error> {
        self.0.serialize_key(&NonFinite(k))
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), C::Error> {
        self.0.serialize_value(&NonFinite(v))
    }
    fn end(self) -> Result<C::Ok, C::Error> {
        self.0.end()
    }
}

/// A `serde_json::Value` read with the convention.
struct In(Value);

fn unexpected(v: &Value) -> de::Unexpected<'_> {
    match v {
        Value::Null => de::Unexpected::Unit,
        Value::Bool(b) => de::Unexpected::Bool(*b),
        Value::Number(n) => n.as_f64().map_or(de::Unexpected::Other("number"), |f| {
            de::Unexpected::Float(f)
        }),
        Value::String(s) => de::Unexpected::Str(s),
        Value::Array(_) => de::Unexpected::Seq,
        Value::Object(_) => de::Unexpected::Map,
    }
}

impl In {
    /// The float this value stands for in a float field.
    fn float(&self, what: &'static str) -> Result<f64, serde_json::Error> {
        match &self.0 {
            Value::Number(n) => n.as_f64().ok_or_else(|| {
                de::Error::invalid_value(unexpected(&self.0), &"a number or NaN/Infinity/-Infinity")
            }),
            Value::String(s) => non_finite_value(s).ok_or_else(|| {
                de::Error::invalid_value(
                    de::Unexpected::Str(s),
                    &format!("a {what}: a number, \"NaN\", \"Infinity\" or \"-Infinity\"").as_str(),
                )
            }),
            other => Err(de::Error::invalid_type(
                unexpected(other),
                &format!("a {what}: a number, \"NaN\", \"Infinity\" or \"-Infinity\"").as_str(),
            )),
        }
    }
}

impl<'de> de::Deserializer<'de> for In {
    type Error = serde_json::Error;

    fn deserialize_any<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Self::Error> {
        match self.0 {
            Value::Null => v.visit_unit(),
            Value::Bool(b) => v.visit_bool(b),
            Value::Number(n) => {
                if let Some(u) = n.as_u64() {
                    v.visit_u64(u)
                } else if let Some(i) = n.as_i64() {
                    v.visit_i64(i)
                } else {
                    v.visit_f64(n.as_f64().unwrap_or(f64::NAN))
                }
            }
            Value::String(s) => v.visit_string(s),
            Value::Array(a) => {
                let len = a.len();
                let mut seq = Seq(a.into_iter());
                let out = v.visit_seq(&mut seq)?;
                if seq.0.len() == 0 {
                    Ok(out)
                } else {
                    Err(de::Error::invalid_length(len, &"fewer elements"))
                }
            }
            Value::Object(m) => v.visit_map(Obj {
                iter: m.into_iter(),
                value: None,
            }),
        }
    }

    fn deserialize_f64<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Self::Error> {
        v.visit_f64(self.float("double")?)
    }

    fn deserialize_f32<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Self::Error> {
        let x = self.float("float")?;
        if x.is_finite() && x.abs() > f64::from(f32::MAX) {
            return Err(de::Error::custom(format!(
                "{x:e} is out of the range of a 32-bit float (largest magnitude {:e})",
                f32::MAX
            )));
        }
        v.visit_f32(x as f32)
    }

    fn deserialize_option<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Self::Error> {
        match self.0 {
            Value::Null => v.visit_none(),
            other => v.visit_some(In(other)),
        }
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        v: V,
    ) -> Result<V::Value, Self::Error> {
        v.visit_newtype_struct(self)
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        name: &'static str,
        variants: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, Self::Error> {
        de::Deserializer::deserialize_enum(self.0, name, variants, v)
    }

    fn deserialize_ignored_any<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Self::Error> {
        v.visit_unit()
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 char str string bytes byte_buf unit
        unit_struct seq tuple tuple_struct map struct identifier
    }
}

struct Seq(std::vec::IntoIter<Value>);

impl<'de> de::SeqAccess<'de> for Seq {
    type Error = serde_json::Error;
    fn next_element_seed<T: de::DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Self::Error> {
        match self.0.next() {
            Some(v) => seed.deserialize(In(v)).map(Some),
            None => Ok(None),
        }
    }
    fn size_hint(&self) -> Option<usize> {
        Some(self.0.len())
    }
}

struct Obj {
    iter: <Map<String, Value> as IntoIterator>::IntoIter,
    value: Option<Value>,
}

impl<'de> de::MapAccess<'de> for Obj {
    type Error = serde_json::Error;
    fn next_key_seed<K: de::DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, Self::Error> {
        match self.iter.next() {
            Some((k, v)) => {
                self.value = Some(v);
                seed.deserialize(In(Value::String(k))).map(Some)
            }
            None => Ok(None),
        }
    }
    fn next_value_seed<V: de::DeserializeSeed<'de>>(
        &mut self,
        seed: V,
    ) -> Result<V::Value, Self::Error> {
        match self.value.take() {
            Some(v) => seed.deserialize(In(v)),
            None => Err(de::Error::custom(
                "a map value was asked for before its key",
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use serde_json::json;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    #[serde(default, deny_unknown_fields)]
    struct T {
        d: Vec<f64>,
        f: f32,
        name: String,
        inner: Option<Box<T>>,
    }

    impl Default for T {
        fn default() -> Self {
            T {
                d: vec![],
                f: 0.0,
                name: String::new(),
                inner: None,
            }
        }
    }

    #[test]
    fn non_finite_floats_round_trip_as_strings() {
        let t = T {
            d: vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1.5],
            f: f32::NEG_INFINITY,
            name: "NaN".into(),
            inner: Some(Box::new(T {
                f: f32::NAN,
                ..T::default()
            })),
        };
        let v = to_value(&t).unwrap();
        assert_eq!(v["d"], json!(["NaN", "Infinity", "-Infinity", 1.5]));
        assert_eq!(v["f"], json!("-Infinity"));
        assert_eq!(v["name"], json!("NaN"));
        assert_eq!(v["inner"]["f"], json!("NaN"));
        let back: T = from_value(v).unwrap();
        assert!(back.d[0].is_nan());
        assert_eq!(&back.d[1..], &[f64::INFINITY, f64::NEG_INFINITY, 1.5]);
        assert_eq!(back.f, f32::NEG_INFINITY);
        assert_eq!(back.name, "NaN");
        assert!(back.inner.unwrap().f.is_nan());
    }

    #[test]
    fn out_of_range_f32_and_wrong_strings_are_errors() {
        let e = from_value::<T>(json!({"f": 1e39})).unwrap_err().to_string();
        assert!(
            e.contains("1e39 is out of the range of a 32-bit float"),
            "{e}"
        );
        assert_eq!(
            from_value::<T>(json!({"f": -3.4e38})).unwrap().f,
            -3.4e38_f32
        );
        // A double field takes the whole f64 range.
        assert_eq!(
            from_value::<T>(json!({"d": [1e300]})).unwrap().d,
            vec![1e300]
        );
        let e = from_value::<T>(json!({"d": ["nan"]}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"NaN\", \"Infinity\" or \"-Infinity\""), "{e}");
        let e = from_value::<T>(json!({"d": [null]}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("invalid type: null"), "{e}");
        let e = from_value::<T>(json!({"x": 1})).unwrap_err().to_string();
        assert!(e.contains("unknown field `x`"), "{e}");
        let e = from_value::<T>(json!({"name": 3})).unwrap_err().to_string();
        assert!(e.contains("invalid type"), "{e}");
    }
}
