//! A model's saved state, derived with serde: postcard bytes inside the layer's envelope
//! (magic, format, layout version, GUID, checksum; see `Instance::serialize`), and on
//! every restore a check that each number in the decoded state is finite before the
//! model's own [`SaveState::check_restored`] runs.
//!
//! Postcard bounds every allocation by what the bytes hold (serde pre-allocates at most a
//! cautious size hint), so a crafted length prefix is an error, not an allocation.

use serde::ser::{self, Serialize};

use crate::codec::{CodecError, StateReader, StateWriter};
use crate::model::{Clock, SaveState};

/// Writes the model's state as one length-prefixed postcard record.
pub(crate) fn save<M: SaveState>(model: &M, writer: &mut StateWriter) -> Result<(), String> {
    let bytes = postcard::to_allocvec(model).map_err(|e| format!("the state: {e}"))?;
    writer.put_bytes(&bytes);
    Ok(())
}

/// Reads a state written by [`save`]: decoded whole, every number finite (but for the
/// fields the model names in [`SaveState::MAY_BE_INFINITE`]), then checked by the model.
pub(crate) fn load<M: SaveState>(reader: &mut StateReader, clock: &Clock) -> Result<M, CodecError> {
    let bytes = reader.get_bytes()?;
    let (model, rest): (M, &[u8]) = postcard::take_from_bytes(&bytes)
        .map_err(|e| CodecError::Invalid(format!("the model's state: {e}")))?;
    if !rest.is_empty() {
        return Err(CodecError::Invalid(format!(
            "{} bytes after the model's state",
            rest.len()
        )));
    }
    check_finite(&model, M::MAY_BE_INFINITE).map_err(CodecError::Invalid)?;
    model.check_restored(clock).map_err(CodecError::Invalid)?;
    Ok(model)
}

/// Checks that every `f64` and `f32` in `value` is finite; a field whose path (such as
/// `plant.wind.gust_start`) is in `may_be_infinite` may also be +∞. NaN and -∞ never pass.
/// The error names the first offending field.
pub fn check_finite<T: Serialize + ?Sized>(
    value: &T,
    may_be_infinite: &[&str],
) -> Result<(), String> {
    let mut check = FiniteCheck {
        path: Vec::new(),
        may_be_infinite,
        checking: true,
        fingerprint: crate::codec::FNV_OFFSET,
    };
    value.serialize(&mut check).map_err(|e| e.0)
}

/// A fingerprint of the saved layout of `value`: FNV-1a over its struct and field names
/// and the kinds of its values (not the values, nor the lengths of sequences beyond what
/// `value` holds). A test pins it beside [`SaveState::STATE_VERSION`], so that a change of
/// a saved type shows up as a failing test that asks for a version bump.
pub fn layout_fingerprint<T: Serialize + ?Sized>(value: &T) -> u64 {
    let mut check = FiniteCheck {
        path: Vec::new(),
        may_be_infinite: &[],
        checking: false,
        fingerprint: crate::codec::FNV_OFFSET,
    };
    // Only numbers raise errors, and not while fingerprinting.
    let _ = value.serialize(&mut check);
    check.fingerprint
}

/// A serializer that writes nothing and only looks at the numbers, tracking the field
/// path for the error message.
struct FiniteCheck<'a> {
    path: Vec<String>,
    may_be_infinite: &'a [&'a str],
    /// Whether a number that is not finite is an error (not for the fingerprint).
    checking: bool,
    /// FNV-1a over the names and kinds met, not the values: the layout's fingerprint.
    fingerprint: u64,
}

#[derive(Debug)]
struct NotFinite(String);

impl std::fmt::Display for NotFinite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NotFinite {}

impl ser::Error for NotFinite {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        NotFinite(msg.to_string())
    }
}

impl FiniteCheck<'_> {
    fn mix(&mut self, tag: &[u8]) {
        self.fingerprint = crate::codec::fnv1a64(self.fingerprint, tag);
        // A separator, so that "ab" + "c" differs from "a" + "bc".
        self.fingerprint = crate::codec::fnv1a64(self.fingerprint, b"/");
    }

    fn number(&self, x: f64) -> Result<(), NotFinite> {
        if x.is_finite() || !self.checking {
            return Ok(());
        }
        let path = self.path.join(".");
        if x == f64::INFINITY && self.may_be_infinite.contains(&path.as_str()) {
            return Ok(());
        }
        Err(NotFinite(format!(
            "{} = {x} is not finite",
            if path.is_empty() { "a number" } else { &path }
        )))
    }

    /// Serializes `value` with `segment` appended to the path.
    fn within<T: Serialize + ?Sized>(
        &mut self,
        segment: String,
        value: &T,
    ) -> Result<(), NotFinite> {
        self.path.push(segment);
        let result = value.serialize(&mut *self);
        self.path.pop();
        result
    }
}

/// Sequence and map elements are numbered in the path (`covariance[3]`).
struct Elements<'c, 'a> {
    check: &'c mut FiniteCheck<'a>,
    index: usize,
}

impl<'c, 'a> Elements<'c, 'a> {
    fn of(check: &'c mut FiniteCheck<'a>) -> Self {
        Elements { check, index: 0 }
    }

    fn element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), NotFinite> {
        let index = self.index;
        self.index += 1;
        let Some(last) = self.check.path.last_mut() else {
            return self.check.within(format!("[{index}]"), value);
        };
        // The parent's segment names the element while it is looked at.
        let parent = last.len();
        last.push_str(&format!("[{index}]"));
        let result = value.serialize(&mut *self.check);
        if let Some(last) = self.check.path.last_mut() {
            last.truncate(parent);
        }
        result
    }
}

/// Serializer methods for values that hold no number: only their kind is fingerprinted.
macro_rules! primitives {
    ($($method:ident: $ty:ty),+) => {$(
        fn $method(self, _: $ty) -> Result<(), NotFinite> {
            self.mix(stringify!($ty).as_bytes());
            Ok(())
        }
    )+};
}

impl<'c, 'a> ser::Serializer for &'c mut FiniteCheck<'a> {
    type Ok = ();
    type Error = NotFinite;
    type SerializeSeq = Elements<'c, 'a>;
    type SerializeTuple = Elements<'c, 'a>;
    type SerializeTupleStruct = Elements<'c, 'a>;
    type SerializeTupleVariant = Elements<'c, 'a>;
    type SerializeMap = Elements<'c, 'a>;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    fn serialize_f64(self, v: f64) -> Result<(), NotFinite> {
        self.mix(b"f64");
        self.number(v)
    }
    fn serialize_f32(self, v: f32) -> Result<(), NotFinite> {
        self.mix(b"f32");
        self.number(f64::from(v))
    }
    primitives!(
        serialize_bool: bool,
        serialize_i8: i8,
        serialize_i16: i16,
        serialize_i32: i32,
        serialize_i64: i64,
        serialize_u8: u8,
        serialize_u16: u16,
        serialize_u32: u32,
        serialize_u64: u64,
        serialize_char: char,
        serialize_str: &str,
        serialize_bytes: &[u8]
    );
    fn serialize_none(self) -> Result<(), NotFinite> {
        self.mix(b"none");
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Result<(), NotFinite> {
        self.mix(b"some");
        value.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), NotFinite> {
        self.mix(b"unit");
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), NotFinite> {
        Ok(())
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
    ) -> Result<(), NotFinite> {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<(), NotFinite> {
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        value: &T,
    ) -> Result<(), NotFinite> {
        self.within(variant.to_string(), value)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Elements<'c, 'a>, NotFinite> {
        self.mix(b"seq");
        Ok(Elements::of(self))
    }
    fn serialize_tuple(self, _: usize) -> Result<Elements<'c, 'a>, NotFinite> {
        self.mix(b"tuple");
        Ok(Elements::of(self))
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Elements<'c, 'a>, NotFinite> {
        Ok(Elements::of(self))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Elements<'c, 'a>, NotFinite> {
        Ok(Elements::of(self))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Elements<'c, 'a>, NotFinite> {
        self.mix(b"map");
        Ok(Elements::of(self))
    }
    fn serialize_struct(self, name: &'static str, _: usize) -> Result<Self, NotFinite> {
        self.mix(name.as_bytes());
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, NotFinite> {
        Ok(self)
    }
}

/// The element traits of sequences, tuples and tuple structs and variants: each element
/// is numbered in the path.
macro_rules! elements {
    ($($trait:ident :: $method:ident),+) => {$(
        impl ser::$trait for Elements<'_, '_> {
            type Ok = ();
            type Error = NotFinite;
            fn $method<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), NotFinite> {
                self.element(value)
            }
            fn end(self) -> Result<(), NotFinite> {
                Ok(())
            }
        }
    )+};
}

elements!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

impl ser::SerializeMap for Elements<'_, '_> {
    type Ok = ();
    type Error = NotFinite;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result<(), NotFinite> {
        // A key and its value share the entry's number.
        let result = self.element(key);
        self.index -= 1;
        result
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), NotFinite> {
        self.element(value)
    }
    fn end(self) -> Result<(), NotFinite> {
        Ok(())
    }
}

/// The field traits of structs and struct variants: each field is named in the path.
macro_rules! fields {
    ($($trait:ident),+) => {$(
        impl ser::$trait for &mut FiniteCheck<'_> {
            type Ok = ();
            type Error = NotFinite;
            fn serialize_field<T: Serialize + ?Sized>(
                &mut self,
                key: &'static str,
                value: &T,
            ) -> Result<(), NotFinite> {
                self.mix(key.as_bytes());
                self.within(key.to_string(), value)
            }
            fn end(self) -> Result<(), NotFinite> {
                Ok(())
            }
        }
    )+};
}

fields!(SerializeStruct, SerializeStructVariant);

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Serialize)]
    struct Inner {
        x: f64,
        list: Vec<(f64, f64)>,
        maybe: Option<f64>,
    }

    #[derive(serde::Serialize)]
    struct Outer {
        count: u32,
        inner: Inner,
        never: f64,
    }

    fn outer(list: Vec<(f64, f64)>, maybe: Option<f64>, never: f64) -> Outer {
        Outer {
            count: 3,
            inner: Inner {
                x: 1.0,
                list,
                maybe,
            },
            never,
        }
    }

    #[test]
    fn finite_numbers_pass_and_the_first_bad_one_is_named_by_its_path() {
        assert_eq!(
            check_finite(&outer(vec![(1.0, 2.0)], Some(0.5), 0.0), &[]),
            Ok(())
        );
        assert_eq!(
            check_finite(&outer(vec![(1.0, 2.0), (3.0, f64::NAN)], None, 0.0), &[]),
            Err("inner.list[1][1] = NaN is not finite".to_string())
        );
        assert_eq!(
            check_finite(&outer(vec![], Some(f64::NEG_INFINITY), 0.0), &[]),
            Err("inner.maybe = -inf is not finite".to_string())
        );
        // The path is restored after a sequence: the field after it is named right.
        assert_eq!(
            check_finite(&outer(vec![(1.0, 2.0)], None, f64::INFINITY), &[]),
            Err("never = inf is not finite".to_string())
        );
    }

    #[test]
    fn only_named_fields_may_be_infinite_and_never_nan() {
        let allowed = ["never"];
        assert_eq!(
            check_finite(&outer(vec![], None, f64::INFINITY), &allowed),
            Ok(())
        );
        assert!(check_finite(&outer(vec![], None, f64::NAN), &allowed).is_err());
        assert!(check_finite(&outer(vec![], None, f64::NEG_INFINITY), &allowed).is_err());
        assert!(check_finite(&outer(vec![], Some(f64::INFINITY), 0.0), &allowed).is_err());
    }

    #[test]
    fn the_fingerprint_sees_the_layout_not_the_values() {
        // The same names in another order.
        #[derive(serde::Serialize)]
        #[serde(rename = "Outer")]
        struct Swapped {
            count: u32,
            never: f64,
            inner: Inner,
        }
        let a = outer(vec![(1.0, 2.0)], Some(0.5), 0.0);
        let b = outer(vec![(3.0, f64::NAN)], Some(-7.0), 1e300);
        assert_eq!(layout_fingerprint(&a), layout_fingerprint(&b));
        let swapped = Swapped {
            count: 3,
            never: 0.0,
            inner: Inner {
                x: 1.0,
                list: vec![(1.0, 2.0)],
                maybe: Some(0.5),
            },
        };
        assert_ne!(layout_fingerprint(&a), layout_fingerprint(&swapped));
    }
}
