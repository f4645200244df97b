//! Structure identity: leg chain, couplings and mirror option (docs/model.md §1.6).

use std::fmt;
use std::str::FromStr;

use super::chain::LegChain;
use super::coupling::{BaseCoupling, PlatformCoupling};

/// A parallel-robot structure `6-<chain>:G<u>P<v>[:mirror]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Structure {
    /// Leg chain.
    pub chain: LegChain,
    /// Base coupling.
    pub base: BaseCoupling,
    /// Platform coupling.
    pub platform: PlatformCoupling,
    /// Legs 2, 4, 6 mirrored (negated d-parameters, G6 only; docs/model.md §1.5).
    pub mirror: bool,
}

/// Error parsing a short structure name.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("invalid structure name `{name}`: {reason} (expected e.g. `6-RUS:G6P4` or `6-RUS:G6P4:mirror`)")]
pub struct StructureNameError {
    /// The name given.
    pub name: String,
    /// What is wrong.
    pub reason: String,
}

impl Structure {
    /// Canonical short name, e.g. `6-RUS:G6P4` or `6-RUS:G6P4:mirror`.
    pub fn short_name(&self) -> String {
        self.to_string()
    }
}

impl fmt::Display for Structure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "6-{}:{}{}", self.chain, self.base, self.platform)?;
        if self.mirror {
            f.write_str(":mirror")?;
        }
        Ok(())
    }
}

impl FromStr for Structure {
    type Err = StructureNameError;

    /// Parses the short form `6-<chain>:G<u>P<v>[:mirror]`. Catalog names
    /// (`P6RRRRRR10V6G6P4A1`) are resolved by [`crate::robot::catalog`].
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |reason: &str| StructureNameError { name: s.to_string(), reason: reason.into() };
        let mut parts = s.trim().split(':');
        let chain = parts.next().unwrap_or_default().parse::<LegChain>().map_err(|e| err(&e.to_string()))?;
        let couplings = parts.next().ok_or_else(|| err("missing couplings `G<u>P<v>`"))?;
        let upper = couplings.to_ascii_uppercase();
        let split = upper.find('P').ok_or_else(|| err("missing platform coupling `P<v>`"))?;
        let base = upper[..split].parse::<BaseCoupling>().map_err(|e| err(&e.to_string()))?;
        let platform = upper[split..].parse::<PlatformCoupling>().map_err(|e| err(&e.to_string()))?;
        let mirror = match parts.next() {
            None => false,
            Some(m) if m.eq_ignore_ascii_case("mirror") => true,
            Some(_) => return Err(err("only the suffix `:mirror` is allowed")),
        };
        if parts.next().is_some() {
            return Err(err("too many `:`-separated parts"));
        }
        if mirror && base.number() != 6 {
            return Err(err("the mirror option exists for base coupling G6 only"));
        }
        Ok(Structure { chain, base, platform, mirror })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip() {
        for name in ["6-RUS:G6P4", "6-RRUU:G8P8", "6-RUUR:G6P2:mirror"] {
            let s: Structure = name.parse().unwrap();
            assert_eq!(s.to_string(), name);
        }
        assert!("6-RUS:G10P1".parse::<Structure>().is_err());
        assert!("6-RUS:G1P7".parse::<Structure>().is_err());
        assert!("6-RUS:G1P1:mirror".parse::<Structure>().is_err());
    }
}
