//! Fixed-length number arrays (`q_min = [20.0, 0.0, -180.0]`) must have
//! exactly their length.
//!
//! serde's `[f64; N]` reads the first N elements and the TOML reader does not
//! object to the rest, so `q_min = [20, 0, -180, 999]` used to load with the
//! 999 dropped, and `marker_mm = [80, 20, 150, "junk"]` with the junk. Every
//! array field of the config is read through [`exact`] instead
//! (`#[serde(deserialize_with = "arrays::exact")]`).

use serde::Deserialize;
use serde::de::{Deserializer, Error, IgnoredAny};

/// One element as written: a number, or anything else (kept only to count it).
#[derive(Deserialize)]
#[serde(untagged)]
enum Element {
    Number(f64),
    Other(IgnoredAny),
}

/// Reads an array of exactly `N` numbers; the error names the expected length.
pub fn exact<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let elements = Vec::<Element>::deserialize(d)
        .map_err(|_| D::Error::custom(format!("expected an array of {N} numbers")))?;
    let got = elements.len();
    if got != N {
        let plural = if got == 1 { "" } else { "s" };
        return Err(D::Error::custom(format!(
            "expected an array of exactly {N} numbers, got {got} element{plural}"
        )));
    }
    let mut out = [0.0; N];
    for (i, (slot, e)) in out.iter_mut().zip(elements).enumerate() {
        match e {
            Element::Number(v) => *slot = v,
            Element::Other(_) => {
                return Err(D::Error::custom(format!(
                    "element {} is not a number (expected an array of {N} numbers)",
                    i + 1
                )));
            }
        }
    }
    Ok(out)
}
