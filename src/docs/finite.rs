//! Numbers that may not be finite, in a document: JSON has no NaN or infinity, so such a number
//! is written as `null` (as serde_json writes it anyway), and `null` reads back as NaN for an
//! `f64` and as `None` for an `Option<f64>`. Use it as `#[serde(with = "finite")]` on an `f64`,
//! an `Option<f64>`, or an array or `Vec` of them; the schema of an `f64` field so marked says
//! `#[schema(nullable)]`.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A number, or a collection of numbers, written with non-finite values as `null`.
pub trait Finite: Sized {
    fn write<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error>;
    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error>;
}

impl Finite for f64 {
    fn write<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.is_finite() {
            s.serialize_f64(*self)
        } else {
            s.serialize_none()
        }
    }

    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

impl Finite for Option<f64> {
    fn write<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.unwrap_or(f64::NAN).write(s)
    }

    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Option::<f64>::deserialize(d)
    }
}

impl<T: Finite> Finite for Vec<T> {
    fn write<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter().map(Out))
    }

    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<In<T>>::deserialize(d)?;
        Ok(v.into_iter().map(|x| x.0).collect())
    }
}

impl<T: Finite> Finite for [T; 3] {
    fn write<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter().map(Out))
    }

    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(<[In<T>; 3]>::deserialize(d)?.map(|x| x.0))
    }
}

/// One element written through `Finite`.
struct Out<'a, T>(&'a T);

impl<T: Finite> Serialize for Out<'_, T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.write(s)
    }
}

/// One element read through `Finite`.
struct In<T>(T);

impl<'de, T: Finite> Deserialize<'de> for In<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        T::read(d).map(In)
    }
}

pub fn serialize<T: Finite, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
    v.write(s)
}

pub fn deserialize<'de, T: Finite, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
    T::read(d)
}

/// NaN: the value of an `f64` field a document leaves out.
pub fn nan() -> f64 {
    f64::NAN
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[derive(Debug, Serialize, Deserialize)]
    struct Doc {
        #[serde(with = "super")]
        a: f64,
        #[serde(with = "super")]
        b: Option<f64>,
        #[serde(with = "super")]
        c: Vec<Vec<f64>>,
        #[serde(with = "super")]
        d: [Option<f64>; 3],
    }

    #[test]
    fn a_number_that_is_not_finite_is_written_as_null_and_read_back_as_nan_or_none() {
        let doc = Doc {
            a: f64::INFINITY,
            b: Some(f64::NAN),
            c: vec![vec![1.5, f64::NAN], vec![]],
            d: [Some(2.0), None, Some(f64::NEG_INFINITY)],
        };
        let text = serde_json::to_string(&doc).unwrap();
        assert_eq!(
            text,
            r#"{"a":null,"b":null,"c":[[1.5,null],[]],"d":[2.0,null,null]}"#
        );
        let back: Doc = serde_json::from_str(&text).unwrap();
        assert!(back.a.is_nan() && back.b.is_none() && back.c[0][1].is_nan());
        assert_eq!((back.c[0][0], back.d), (1.5, [Some(2.0), None, None]));
        let plain =
            json!({"a": 0.1, "b": 3e-7, "c": [[0.30000000000000004]], "d": [1.0, 2.0, 3.0]});
        let v: Doc = serde_json::from_value(plain.clone()).unwrap();
        assert_eq!(serde_json::to_value(&v).unwrap(), plain);
    }
}
