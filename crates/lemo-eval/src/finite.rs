//! The first non-finite number of any serialisable value, with its path (`joints.mpjpe_mm`,
//! `joints.per_frame_mm[3]`): JSON writes NaN and infinity as `null`, which would pass a broken
//! metric as an absent one, so reports are checked with this before they are written.

use std::fmt;

use serde::Serialize;
use serde::ser;

/// The path and value of the first NaN or infinity in `value`, if any.
pub fn first_non_finite<T: Serialize + ?Sized>(value: &T) -> Option<(String, f64)> {
    let mut f = Finder {
        path: Vec::new(),
        found: None,
    };
    // the finder's only error is "found": the search stops there
    let _ = value.serialize(&mut f);
    f.found
}

struct Finder {
    path: Vec<String>,
    found: Option<(String, f64)>,
}

impl Finder {
    fn check(&mut self, v: f64) -> Result<(), Found> {
        if v.is_finite() {
            return Ok(());
        }
        let mut p = String::new();
        for part in &self.path {
            if !p.is_empty() && !part.starts_with('[') {
                p.push('.');
            }
            p.push_str(part);
        }
        self.found = Some((p, v));
        Err(Found)
    }

    fn nested<T: Serialize + ?Sized>(&mut self, part: String, v: &T) -> Result<(), Found> {
        self.path.push(part);
        let r = v.serialize(&mut *self);
        self.path.pop();
        r
    }
}

/// The search's stop signal.
#[derive(Debug)]
struct Found;

impl fmt::Display for Found {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("non-finite value found")
    }
}

impl std::error::Error for Found {}

impl ser::Error for Found {
    fn custom<M: fmt::Display>(_: M) -> Self {
        Found
    }
}

macro_rules! ignore {
    ($($name:ident: $t:ty),*) => {
        $(fn $name(self, _: $t) -> Result<(), Found> { Ok(()) })*
    };
}

impl ser::Serializer for &mut Finder {
    type Ok = ();
    type Error = Found;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeTupleVariant = Self;
    type SerializeMap = Self;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    ignore!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32,
        serialize_i64: i64, serialize_u8: u8, serialize_u16: u16, serialize_u32: u32,
        serialize_u64: u64, serialize_char: char, serialize_str: &str, serialize_bytes: &[u8],
        serialize_unit_struct: &'static str);

    fn serialize_f32(self, v: f32) -> Result<(), Found> {
        self.check(f64::from(v))
    }
    fn serialize_f64(self, v: f64) -> Result<(), Found> {
        self.check(v)
    }
    fn serialize_none(self) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<(), Found> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), Found> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<(), Found> {
        self.nested(variant.to_string(), v)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self, Found> {
        self.path.push("[0]".into());
        Ok(self)
    }
    fn serialize_tuple(self, len: usize) -> Result<Self, Found> {
        self.serialize_seq(Some(len))
    }
    fn serialize_tuple_struct(self, _: &'static str, len: usize) -> Result<Self, Found> {
        self.serialize_seq(Some(len))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        len: usize,
    ) -> Result<Self, Found> {
        self.serialize_seq(Some(len))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self, Found> {
        self.path.push(String::new());
        Ok(self)
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, Found> {
        self.path.push(String::new());
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, Found> {
        self.path.push(String::new());
        Ok(self)
    }
}

/// Sequences: the element index is the last path part (`[k]`), counted up per element.
fn seq_element<T: Serialize + ?Sized>(f: &mut Finder, v: &T) -> Result<(), Found> {
    v.serialize(&mut *f)?;
    if let Some(last) = f.path.last_mut() {
        let k: usize = last
            .trim_start_matches('[')
            .trim_end_matches(']')
            .parse()
            .unwrap_or(0);
        *last = format!("[{}]", k + 1);
    }
    Ok(())
}

/// Struct fields: the field name replaces the last path part.
fn struct_field<T: Serialize + ?Sized>(f: &mut Finder, key: &str, v: &T) -> Result<(), Found> {
    if let Some(last) = f.path.last_mut() {
        *last = key.to_string();
    }
    v.serialize(&mut *f)
}

fn end(f: &mut Finder) -> Result<(), Found> {
    f.path.pop();
    Ok(())
}

impl ser::SerializeSeq for &mut Finder {
    type Ok = ();
    type Error = Found;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
        seq_element(self, v)
    }
    fn end(self) -> Result<(), Found> {
        end(self)
    }
}

impl ser::SerializeTuple for &mut Finder {
    type Ok = ();
    type Error = Found;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
        seq_element(self, v)
    }
    fn end(self) -> Result<(), Found> {
        end(self)
    }
}

impl ser::SerializeTupleStruct for &mut Finder {
    type Ok = ();
    type Error = Found;
    fn serialize_field<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
        seq_element(self, v)
    }
    fn end(self) -> Result<(), Found> {
        end(self)
    }
}

impl ser::SerializeTupleVariant for &mut Finder {
    type Ok = ();
    type Error = Found;
    fn serialize_field<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
        seq_element(self, v)
    }
    fn end(self) -> Result<(), Found> {
        end(self)
    }
}

impl ser::SerializeMap for &mut Finder {
    type Ok = ();
    type Error = Found;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, _: &T) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
        v.serialize(&mut **self)
    }
    fn end(self) -> Result<(), Found> {
        end(self)
    }
}

impl ser::SerializeStruct for &mut Finder {
    type Ok = ();
    type Error = Found;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), Found> {
        struct_field(self, key, v)
    }
    fn end(self) -> Result<(), Found> {
        end(self)
    }
}

impl ser::SerializeStructVariant for &mut Finder {
    type Ok = ();
    type Error = Found;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), Found> {
        struct_field(self, key, v)
    }
    fn end(self) -> Result<(), Found> {
        end(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Inner {
        a: f64,
        list: Vec<Option<f64>>,
    }

    #[derive(Serialize)]
    struct Outer {
        n: usize,
        inner: Option<Inner>,
        tail: f64,
    }

    #[test]
    fn finds_the_first_non_finite_number_with_its_path() {
        let ok = Outer {
            n: 1,
            inner: Some(Inner {
                a: 1.0,
                list: vec![Some(2.0), None],
            }),
            tail: 3.0,
        };
        assert_eq!(first_non_finite(&ok), None);
        let bad = Outer {
            n: 1,
            inner: Some(Inner {
                a: 1.0,
                list: vec![Some(2.0), None, Some(f64::NAN)],
            }),
            tail: f64::INFINITY,
        };
        let (path, v) = first_non_finite(&bad).unwrap();
        assert_eq!(path, "inner.list[2]");
        assert!(v.is_nan());
        let tail = Outer {
            n: 1,
            inner: None,
            tail: f64::NEG_INFINITY,
        };
        assert_eq!(
            first_non_finite(&tail),
            Some(("tail".to_string(), f64::NEG_INFINITY))
        );
    }
}
