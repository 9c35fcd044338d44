//! Fixed-length number arrays (coordinates, z-ranges, offsets), read strictly.
//!
//! Reading a TOML file, `toml` fills a `[Real; N]` from the first N numbers of a longer array
//! and drops the rest, so `z = [0.0, 1.0, 3.0]` would silently become `[0.0, 1.0]` (an
//! override on the command line, read another way, was refused). These readers take the array
//! whole and refuse any other length, with the file's line and column like every other error.

use std::collections::BTreeMap;

use serde::de::Error;
use serde::{Deserialize, Deserializer};

use crate::math::Real;

fn exact<E: Error, const N: usize>(v: Vec<Real>) -> Result<[Real; N], E> {
    let n = v.len();
    v.try_into()
        .map_err(|_| E::invalid_length(n, &format!("exactly {N} numbers").as_str()))
}

/// `[Real; N]`.
pub fn array<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[Real; N], D::Error> {
    exact(Vec::<Real>::deserialize(d)?)
}

/// `Option<[Real; N]>`.
pub fn option_array<'de, D: Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<Option<[Real; N]>, D::Error> {
    Option::<Vec<Real>>::deserialize(d)?.map(exact).transpose()
}

/// `Vec<[Real; N]>`: a list of points.
pub fn points<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<Vec<[Real; N]>, D::Error> {
    Vec::<Vec<Real>>::deserialize(d)?
        .into_iter()
        .map(exact)
        .collect()
}

/// `Option<Vec<[Real; N]>>`.
pub fn option_points<'de, D: Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<Option<Vec<[Real; N]>>, D::Error> {
    Option::<Vec<Vec<Real>>>::deserialize(d)?
        .map(|v| v.into_iter().map(exact).collect())
        .transpose()
}

/// `BTreeMap<String, Vec<[Real; N]>>`: lists of points by name.
pub fn points_by_name<'de, D: Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<BTreeMap<String, Vec<[Real; N]>>, D::Error> {
    BTreeMap::<String, Vec<Vec<Real>>>::deserialize(d)?
        .into_iter()
        .map(|(k, v)| Ok((k, v.into_iter().map(exact).collect::<Result<_, _>>()?)))
        .collect()
}
