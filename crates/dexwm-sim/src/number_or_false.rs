//! Serde for an optional number in config files: a number, or `false` for
//! none (TOML has no null). Use as `#[serde(with = "dexwm_sim::number_or_false")]`.

use serde::{Deserialize, Deserializer, Serializer, de::Error};

/// Writes `Some(x)` as the number, `None` as `false`.
pub fn serialize<S: Serializer>(value: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match value {
        Some(x) => s.serialize_f64(*x),
        None => s.serialize_bool(false),
    }
}

/// Reads a number as `Some`, `false` (or null) as `None`; refuses `true`.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum NumberOrFalse {
        Number(f64),
        Flag(bool),
        Null(()),
    }
    match NumberOrFalse::deserialize(d)? {
        NumberOrFalse::Number(x) => Ok(Some(x)),
        NumberOrFalse::Flag(false) | NumberOrFalse::Null(()) => Ok(None),
        NumberOrFalse::Flag(true) => Err(D::Error::custom("expected a number, or false for none; got true")),
    }
}
