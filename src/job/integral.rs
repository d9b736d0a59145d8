//! Whole numbers in JSON bodies. JSON Schema's `integer` is any number with a zero fraction, so
//! `856.0` is as valid as `856`; serde's integer types take only the second. These take both,
//! and refuse a fraction, a negative count or a number beyond the type, naming the value.

use serde::de::{self, Deserializer, Visitor};
use std::fmt;
use std::marker::PhantomData;

struct Whole<T>(PhantomData<T>);

impl<'de, T: TryFrom<u64>> Visitor<'de> for Whole<T> {
    type Value = T;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a whole number ({})", std::any::type_name::<T>())
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<T, E> {
        T::try_from(v).map_err(|_| E::custom(format!("{v} is too large")))
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<T, E> {
        let u = u64::try_from(v).map_err(|_| E::custom(format!("{v} is negative")))?;
        self.visit_u64(u)
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<T, E> {
        // 2^64 as f64 is the first value past u64::MAX.
        if v.fract() != 0.0 || !(0.0..18_446_744_073_709_551_616.0).contains(&v) {
            return Err(E::custom(format!("{v} is not a whole number from 0")));
        }
        self.visit_u64(v as u64)
    }
}

struct MaybeWhole<T>(PhantomData<T>);

impl<'de, T: TryFrom<u64>> Visitor<'de> for MaybeWhole<T> {
    type Value = Option<T>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a whole number or null")
    }

    fn visit_none<E: de::Error>(self) -> Result<Option<T>, E> {
        Ok(None)
    }

    fn visit_unit<E: de::Error>(self) -> Result<Option<T>, E> {
        Ok(None)
    }

    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Option<T>, D::Error> {
        whole(d).map(Some)
    }
}

/// A whole number (`deserialize_with`).
pub fn whole<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<T, D::Error> {
    d.deserialize_any(Whole::<T>(PhantomData))
}

/// An optional whole number (`deserialize_with`, with `#[serde(default)]`).
pub fn option<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<Option<T>, D::Error> {
    d.deserialize_option(MaybeWhole::<T>(PhantomData))
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    struct Counts {
        #[serde(default, deserialize_with = "super::option")]
        n: Option<usize>,
        #[serde(default, deserialize_with = "super::option")]
        seed: Option<u64>,
        #[serde(deserialize_with = "super::whole")]
        k: u32,
    }

    fn read(s: &str) -> serde_json::Result<Counts> {
        serde_json::from_str(s)
    }

    #[test]
    fn whole_numbers_may_be_written_with_a_zero_fraction() {
        let c = read(r#"{"n": 856.0, "seed": 18446744073709551615, "k": 3}"#).unwrap();
        assert_eq!(
            c,
            Counts {
                n: Some(856),
                seed: Some(u64::MAX),
                k: 3
            }
        );
        let c = read(r#"{"n": null, "k": 1e2}"#).unwrap();
        assert_eq!(
            c,
            Counts {
                n: None,
                seed: None,
                k: 100
            }
        );
        for (bad, says) in [
            (r#"{"k": 1.5}"#, "1.5 is not a whole number"),
            (r#"{"k": -1}"#, "-1 is negative"),
            (r#"{"k": 4294967296}"#, "4294967296 is too large"),
            (r#"{"k": "3"}"#, "a whole number"),
            (r#"{"k": 3, "n": 1e300}"#, "is not a whole number"),
        ] {
            let e = read(bad).unwrap_err().to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
