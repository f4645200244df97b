//! The structure catalog: name resolution and admission rules (docs/model.md §1.6).
//!
//! Every synthesizable structure is a row of `data/structure_catalog.csv`
//! (`structure;name;leg_chain;base_coupling;platform_coupling;actuated_joint;rank_loss;
//! free_angle_ranges`). Names resolve only through these rows: the short form
//! `6-<chain>:G<u>P<v>[:mirror]` picks the row with actuated joint 1, the catalog form
//! `P6RRRRRR10V6G6P4A1` the row of that exact name (A-numbers are per-G/P row numbers).
//!
//! The catalog is small and parsed on demand ([`Catalog::builtin`]); it is not used in
//! per-particle code.

use std::f64::consts::FRAC_PI_2;
use std::fmt;

use super::chain::{DhKind, LegChain};
use super::coupling::{BaseCoupling, PlatformCoupling};
use super::structure::Structure;

/// The catalog shipped with prfit (copy of `reference/structure_catalog.csv`).
pub const BUILTIN_CATALOG_CSV: &str = include_str!("../../data/structure_catalog.csv");

const HEADER: [&str; 8] = [
    "structure",
    "name",
    "leg_chain",
    "base_coupling",
    "platform_coupling",
    "actuated_joint",
    "rank_loss",
    "free_angle_ranges",
];

/// Rank status of the actuation Jacobian of a catalog row (`rank_loss` column, docs/model.md §1.6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RankStatus {
    /// `rank_loss = 0`: full rank, admitted.
    FullRank,
    /// `rank_loss = 1`: structurally rank-deficient, rejected.
    Deficient,
    /// `rank_loss = 3`: unknown; admission needs the numeric rank check.
    Unknown,
}

/// Range of a free twist angle α (one letter of `free_angle_ranges`, docs/model.md §1.6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AlphaRange {
    /// `a`: free in [0, π/2].
    Free,
    /// `p`: fixed to 0 (parallel axes).
    Zero,
    /// `o`: fixed to π/2 (orthogonal axes).
    HalfPi,
    /// `b` or `u`: a range prfit does not support (the row is rejected).
    Unsupported(char),
}

impl AlphaRange {
    /// From its catalog letter.
    pub fn from_letter(c: char) -> Option<Self> {
        match c {
            'a' => Some(Self::Free),
            'p' => Some(Self::Zero),
            'o' => Some(Self::HalfPi),
            'b' | 'u' => Some(Self::Unsupported(c)),
            _ => None,
        }
    }

    /// Its catalog letter.
    pub fn letter(self) -> char {
        match self {
            Self::Free => 'a',
            Self::Zero => 'p',
            Self::HalfPi => 'o',
            Self::Unsupported(c) => c,
        }
    }

    /// The value (rad) the letter fixes the angle to, `None` if not fixed.
    pub fn fixed_value(self) -> Option<f64> {
        match self {
            Self::Zero => Some(0.0),
            Self::HalfPi => Some(FRAC_PI_2),
            Self::Free | Self::Unsupported(_) => None,
        }
    }
}

/// Twist angles α_j that a catalog row fixes, by joint j = 1..6 (rad); the others stay free.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FixedAlphas([Option<f64>; 6]);

impl FixedAlphas {
    /// No angle fixed.
    pub const NONE: Self = Self([None; 6]);

    /// Fixes α of `joint` (1..6) to `value` (rad). Out-of-range joints are ignored.
    pub fn with(mut self, joint: usize, value: f64) -> Self {
        if let Some(slot) = joint.checked_sub(1).and_then(|i| self.0.get_mut(i)) {
            *slot = Some(value);
        }
        self
    }

    /// The fixed value of α_joint (rad), `None` if free (or not a joint 1..6).
    pub fn get(&self, joint: usize) -> Option<f64> {
        joint.checked_sub(1).and_then(|i| self.0.get(i).copied().flatten())
    }

    /// Number of fixed angles.
    pub fn count(&self) -> usize {
        self.0.iter().flatten().count()
    }

    /// `(joint, value)` of every fixed angle in joint order.
    pub fn iter(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.0.iter().enumerate().filter_map(|(i, v)| v.map(|v| (i + 1, v)))
    }
}

/// Result of the admission rules for an entry that is not rejected (docs/model.md §1.6).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Admission {
    /// Admitted (`rank_loss = 0`).
    Admitted,
    /// Rank unknown (`rank_loss = 3`): admit only after the numeric rank check of §1.6, which
    /// model compilation runs (`Model::admit` in evaluation/model.rs).
    NeedsRankCheck,
}

/// One catalog row.
#[derive(Clone, Debug, PartialEq)]
pub struct CatalogEntry {
    /// Chain and couplings (catalog rows carry no mirror option).
    pub structure: Structure,
    /// Catalog name, e.g. `P6RRRRRR10V6G6P4A1`.
    pub name: String,
    /// The row number `A` of the name (per G/P combination).
    pub row: u32,
    /// Actuated joint (only 1 is admitted).
    pub actuated_joint: u8,
    /// Rank status.
    pub rank: RankStatus,
    /// Range of every free α in joint (= `pkin`) order; all [`AlphaRange::Free`] when the
    /// column is empty.
    pub alpha_ranges: Vec<AlphaRange>,
    /// The α's fixed by `p`/`o` letters (rad).
    pub fixed_alphas: FixedAlphas,
}

impl CatalogEntry {
    /// Applies the admission rules 1–3 of docs/model.md §1.6.
    pub fn admission(&self) -> Result<Admission, CatalogError> {
        if self.actuated_joint != 1 {
            return Err(CatalogError::NotActuatedFirst {
                catalog_name: self.name.clone(),
                actuated_joint: self.actuated_joint,
            });
        }
        if let Some(letter) = self.alpha_ranges.iter().find_map(|r| match r {
            AlphaRange::Unsupported(c) => Some(*c),
            _ => None,
        }) {
            return Err(CatalogError::UnsupportedAngleRange { catalog_name: self.name.clone(), letter });
        }
        match self.rank {
            RankStatus::FullRank => Ok(Admission::Admitted),
            RankStatus::Unknown => Ok(Admission::NeedsRankCheck),
            RankStatus::Deficient => Err(CatalogError::RankDeficient {
                structure: self.structure.to_string(),
                catalog_name: self.name.clone(),
            }),
        }
    }

    /// The entry's structure with the mirror option (docs/model.md §1.5: G6 only).
    pub fn with_mirror(&self, mirror: bool) -> Result<Structure, CatalogError> {
        if mirror && self.structure.base.number() != 6 {
            return Err(CatalogError::MirrorNotAllowed { structure: self.structure.to_string() });
        }
        Ok(Structure { mirror, ..self.structure })
    }
}

/// Why a name or structure is not usable (docs/model.md §1.6).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CatalogError {
    /// The name is neither a valid short nor a known catalog name.
    #[error("unknown structure `{name}`: {hint}")]
    UnknownStructure {
        /// The name given.
        name: String,
        /// What would be valid.
        hint: String,
    },
    /// The chain has no actuated-joint-1 row with these couplings.
    #[error(
        "coupling {base}{platform} is not admitted: it is not defined for 6-{chain}{}; available: {available}",
        other_rows_note(other_actuated)
    )]
    CouplingNotDefined {
        /// Leg chain.
        chain: LegChain,
        /// Base coupling asked for.
        base: BaseCoupling,
        /// Platform coupling asked for.
        platform: PlatformCoupling,
        /// Actuated joints of rows that do exist for this combination (none with joint 1).
        other_actuated: Vec<u8>,
        /// The chain's couplings with actuated joint 1, space-separated.
        available: String,
    },
    /// The combination is structurally rank-deficient (`rank_loss = 1`).
    #[error(
        "{structure} ({catalog_name}) is rank-deficient: its actuation Jacobian loses rank for every \
         geometry (catalog rank_loss = 1)"
    )]
    RankDeficient {
        /// Short name.
        structure: String,
        /// Catalog name.
        catalog_name: String,
    },
    /// The row actuates another joint than joint 1.
    #[error("{catalog_name} actuates joint {actuated_joint}; prfit supports actuated joint 1 only")]
    NotActuatedFirst {
        /// Catalog name.
        catalog_name: String,
        /// The row's actuated joint.
        actuated_joint: u8,
    },
    /// The row restricts a free angle to a range prfit does not support.
    #[error("{catalog_name}: free-angle range `{letter}` is not supported (only a, p, o)")]
    UnsupportedAngleRange {
        /// Catalog name.
        catalog_name: String,
        /// The letter (`b` or `u`).
        letter: char,
    },
    /// `:mirror` on a structure without base coupling G6.
    #[error("{structure}: the mirror option exists for base coupling G6 only")]
    MirrorNotAllowed {
        /// Short name without the mirror suffix.
        structure: String,
    },
}

fn other_rows_note(actuated: &[u8]) -> String {
    if actuated.is_empty() {
        String::new()
    } else {
        let list: Vec<String> = actuated.iter().map(u8::to_string).collect();
        format!(" with actuated joint 1 (catalog rows exist only with actuated joint {})", list.join(", "))
    }
}

/// A malformed catalog file.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("structure catalog line {line}: {reason}")]
pub struct CatalogParseError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

/// The parts of a catalog name `P6<stem>G<u>P<v>A<n>`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct CatalogName<'a> {
    /// SerRobLib leg name `S6<stem>`'s stem, e.g. `RRRRRR10V6`.
    stem: &'a str,
    base: u8,
    platform: u8,
    row: u32,
}

/// Parses `P(\d)([RP]+)(\d+)V(\d+)G(\d+)P(\d+)A(\d+)` with 6 legs; `None` if malformed.
fn parse_catalog_name(name: &str) -> Option<CatalogName<'_>> {
    fn run(s: &str, pred: impl Fn(u8) -> bool) -> (&str, &str) {
        let n = s.bytes().take_while(|&b| pred(b)).count();
        s.split_at(n)
    }
    fn digits(s: &str) -> Option<(&str, &str)> {
        let (d, rest) = run(s, |b| b.is_ascii_digit());
        (!d.is_empty()).then_some((d, rest))
    }
    let rest = name.strip_prefix("P6")?;
    let (joints, after) = run(rest, |b| b == b'R' || b == b'P');
    if joints.is_empty() {
        return None;
    }
    let (_, after) = digits(after)?;
    let (_, after) = digits(after.strip_prefix('V')?)?;
    let stem = &rest[..rest.len() - after.len()];
    let (g, after) = digits(after.strip_prefix('G')?)?;
    let (p, after) = digits(after.strip_prefix('P')?)?;
    let (a, after) = digits(after.strip_prefix('A')?)?;
    if !after.is_empty() {
        return None;
    }
    Some(CatalogName { stem, base: g.parse().ok()?, platform: p.parse().ok()?, row: a.parse().ok()? })
}

/// Splits an optional, case-insensitive `:mirror` suffix off a name.
fn split_mirror(name: &str) -> (&str, bool) {
    match name.rsplit_once(':') {
        Some((head, tail)) if tail.trim().eq_ignore_ascii_case("mirror") => (head.trim(), true),
        _ => (name, false),
    }
}

/// All rows of the structure catalog (docs/model.md §1.6).
#[derive(Clone, Debug, PartialEq)]
pub struct Catalog {
    entries: Vec<CatalogEntry>,
}

impl Catalog {
    /// The catalog shipped with prfit.
    ///
    /// # Panics
    /// Never for the embedded file (checked by the tests); it is compile-time data.
    pub fn builtin() -> Catalog {
        Self::parse(BUILTIN_CATALOG_CSV).expect("embedded structure catalog is well-formed")
    }

    /// Parses catalog text (`;`-separated with the header of docs/model.md §1.6).
    pub fn parse(text: &str) -> Result<Catalog, CatalogParseError> {
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let header = lines.next().ok_or(CatalogParseError { line: 1, reason: "empty file".into() })?;
        let fields: Vec<&str> = header.1.split(';').map(str::trim).collect();
        if fields != HEADER {
            return Err(CatalogParseError {
                line: header.0 + 1,
                reason: format!("header must be `{}`", HEADER.join(";")),
            });
        }
        let entries = lines
            .map(|(i, l)| Self::parse_row(l).map_err(|reason| CatalogParseError { line: i + 1, reason }))
            .collect::<Result<Vec<_>, _>>()?;
        for (i, e) in entries.iter().enumerate() {
            if entries[..i].iter().any(|o| o.name == e.name) {
                return Err(CatalogParseError { line: i + 2, reason: format!("duplicate name {}", e.name) });
            }
            if e.actuated_joint == 1
                && entries[..i].iter().any(|o| o.actuated_joint == 1 && o.structure == e.structure)
            {
                return Err(CatalogParseError {
                    line: i + 2,
                    reason: format!("second actuated-joint-1 row for {}", e.structure),
                });
            }
        }
        Ok(Catalog { entries })
    }

    fn parse_row(line: &str) -> Result<CatalogEntry, String> {
        let f: Vec<&str> = line.split(';').map(str::trim).collect();
        let [structure, name, leg, base, platform, actuated, rank, ranges] = f[..] else {
            return Err(format!("expected 8 `;`-separated fields, got {}", f.len()));
        };
        let chain: LegChain = leg.parse().map_err(|e| format!("{e}"))?;
        if structure.parse::<LegChain>().ok() != Some(chain) {
            return Err(format!("structure `{structure}` does not match leg chain `{leg}`"));
        }
        let base: BaseCoupling = base.parse().map_err(|e| format!("{e}"))?;
        let platform: PlatformCoupling = platform.parse().map_err(|e| format!("{e}"))?;
        let parsed = parse_catalog_name(name).ok_or_else(|| format!("malformed catalog name `{name}`"))?;
        if format!("S6{}", parsed.stem) != chain.serroblib_name()
            || parsed.base != base.number()
            || parsed.platform != platform.number()
        {
            return Err(format!("name `{name}` does not match the columns {leg};{base};{platform}"));
        }
        let actuated_joint = actuated
            .parse::<u8>()
            .ok()
            .filter(|j| (1..=6).contains(j))
            .ok_or_else(|| format!("actuated_joint `{actuated}` is not 1..6"))?;
        let rank = match rank {
            "0" => RankStatus::FullRank,
            "1" => RankStatus::Deficient,
            "3" => RankStatus::Unknown,
            other => return Err(format!("rank_loss `{other}` is not 0, 1 or 3")),
        };
        let alpha_joints: Vec<usize> =
            chain.pkin().iter().filter(|p| p.kind == DhKind::Alpha).map(|p| p.joint).collect();
        let alpha_ranges: Vec<AlphaRange> = if ranges.is_empty() {
            vec![AlphaRange::Free; alpha_joints.len()]
        } else {
            ranges
                .chars()
                .map(|c| AlphaRange::from_letter(c).ok_or_else(|| format!("unknown free-angle letter `{c}`")))
                .collect::<Result<_, _>>()?
        };
        if alpha_ranges.len() != alpha_joints.len() {
            return Err(format!(
                "free_angle_ranges `{ranges}` needs {} letters (one per free α of 6-{chain})",
                alpha_joints.len()
            ));
        }
        let fixed_alphas = alpha_joints
            .iter()
            .zip(&alpha_ranges)
            .filter_map(|(&j, r)| r.fixed_value().map(|v| (j, v)))
            .fold(FixedAlphas::NONE, |f, (j, v)| f.with(j, v));
        Ok(CatalogEntry {
            structure: Structure { chain, base, platform, mirror: false },
            name: name.to_string(),
            row: parsed.row,
            actuated_joint,
            rank,
            alpha_ranges,
            fixed_alphas,
        })
    }

    /// All rows in file order.
    pub fn entries(&self) -> &[CatalogEntry] {
        &self.entries
    }

    /// Resolves a short (`6-RUS:G6P4[:mirror]`) or catalog (`P6RRRRRR10V6G6P4A1`) name to its
    /// row. The mirror suffix is accepted (and checked) but not part of the row; use
    /// [`Catalog::resolve_structure`] to keep it. Admission is separate
    /// ([`CatalogEntry::admission`]).
    pub fn resolve(&self, name: &str) -> Result<&CatalogEntry, CatalogError> {
        self.resolve_structure(name).map(|(entry, _)| entry)
    }

    /// Like [`Catalog::resolve`], also returning the structure with the mirror option applied.
    pub fn resolve_structure(&self, name: &str) -> Result<(&CatalogEntry, Structure), CatalogError> {
        let (body, mirror) = split_mirror(name.trim());
        let entry =
            if body.contains(':') { self.resolve_short(name, body)? } else { self.resolve_long(name, body)? };
        Ok((entry, entry.with_mirror(mirror)?))
    }

    fn resolve_short(&self, name: &str, body: &str) -> Result<&CatalogEntry, CatalogError> {
        let unknown = |hint: String| CatalogError::UnknownStructure { name: name.to_string(), hint };
        let (chain, couplings) = body.split_once(':').unwrap_or((body, ""));
        let chain: LegChain = chain.parse().map_err(|_| {
            unknown(format!(
                "unknown leg chain `{chain}`; expected `6-<chain>:G<u>P<v>[:mirror]` with chain RUS, RRRS, \
                 RURU, RUUR or RRUU, or a catalog name like `P6RRRRRR10V6G6P4A1`"
            ))
        })?;
        let couplings = couplings.trim().to_ascii_uppercase();
        let available = || self.available(chain);
        let split = couplings.find('P').filter(|_| couplings.starts_with('G'));
        let Some((g, p)) = split.map(|i| couplings.split_at(i)) else {
            return Err(unknown(format!(
                "couplings `{couplings}` are not of the form `G<u>P<v>`; 6-{chain} has {}",
                available()
            )));
        };
        let base = g.parse::<BaseCoupling>().map_err(|_| {
            unknown(format!(
                "unknown base coupling `{g}` (base couplings are G1..G9); 6-{chain} has {}",
                available()
            ))
        })?;
        let platform = p.parse::<PlatformCoupling>().map_err(|_| {
            unknown(format!(
                "unknown platform coupling `{p}` (platform couplings are P1..P6 and P8); 6-{chain} has {}",
                available()
            ))
        })?;
        self.lookup(&Structure { chain, base, platform, mirror: false })
    }

    fn resolve_long(&self, name: &str, body: &str) -> Result<&CatalogEntry, CatalogError> {
        let upper = body.to_ascii_uppercase();
        let parsed = parse_catalog_name(&upper).ok_or_else(|| CatalogError::UnknownStructure {
            name: name.to_string(),
            hint:
                "expected a short name `6-<chain>:G<u>P<v>[:mirror]` (e.g. `6-RUS:G6P4`) or a catalog name \
                   `P6<leg>G<u>P<v>A<n>` (e.g. `P6RRRRRR10V6G6P4A1`)"
                    .into(),
        })?;
        if let Some(entry) = self.entries.iter().find(|e| e.name == upper) {
            return Ok(entry);
        }
        let leg = format!("S6{}", parsed.stem);
        let Ok(chain) = leg.parse::<LegChain>() else {
            return Err(CatalogError::UnknownStructure {
                name: name.to_string(),
                hint: format!(
                    "leg `{leg}` is not one of S6RRRRRR10V6 (RUS), S6RRRRRR10V3 (RRRS), S6RRRRRR5V2 (RURU), \
                     S6RRRRRR6V2 (RUUR), S6RRRRRR8V2 (RRUU)"
                ),
            });
        };
        let rows: Vec<&str> = self
            .entries
            .iter()
            .filter(|e| {
                e.structure.chain == chain
                    && e.structure.base.number() == parsed.base
                    && e.structure.platform.number() == parsed.platform
            })
            .map(|e| e.name.as_str())
            .collect();
        let hint = if rows.is_empty() {
            format!(
                "6-{chain} has no rows for G{}P{}; it has {}",
                parsed.base,
                parsed.platform,
                self.available(chain)
            )
        } else {
            format!(
                "no row A{}; the rows for G{}P{} are {}",
                parsed.row,
                parsed.base,
                parsed.platform,
                rows.join(", ")
            )
        };
        Err(CatalogError::UnknownStructure { name: name.to_string(), hint })
    }

    /// The actuated-joint-1 row of a structure's chain and couplings (the mirror option is
    /// checked, not matched).
    pub fn lookup(&self, structure: &Structure) -> Result<&CatalogEntry, CatalogError> {
        let same = |e: &&CatalogEntry| {
            e.structure.chain == structure.chain
                && e.structure.base == structure.base
                && e.structure.platform == structure.platform
        };
        let entry = self.entries.iter().filter(same).find(|e| e.actuated_joint == 1).ok_or_else(|| {
            CatalogError::CouplingNotDefined {
                chain: structure.chain,
                base: structure.base,
                platform: structure.platform,
                other_actuated: self.entries.iter().filter(same).map(|e| e.actuated_joint).collect(),
                available: self.available(structure.chain),
            }
        })?;
        entry.with_mirror(structure.mirror)?;
        Ok(entry)
    }

    /// The rows of `chain` that pass the catalog's admission rules, including those that still
    /// need the numeric rank check ([`Admission::NeedsRankCheck`]; model compilation may refuse
    /// them), in file order.
    pub fn admitted(&self, chain: LegChain) -> impl Iterator<Item = &CatalogEntry> + '_ {
        self.entries.iter().filter(move |e| e.structure.chain == chain && e.admission().is_ok())
    }

    /// The coupling combinations of `chain` that have an actuated-joint-1 row, in file order.
    pub fn couplings(&self, chain: LegChain) -> impl Iterator<Item = (BaseCoupling, PlatformCoupling)> + '_ {
        self.entries
            .iter()
            .filter(move |e| e.structure.chain == chain && e.actuated_joint == 1)
            .map(|e| (e.structure.base, e.structure.platform))
    }

    fn available(&self, chain: LegChain) -> String {
        let list: Vec<String> = self.couplings(chain).map(|(g, p)| format!("{g}{p}")).collect();
        if list.is_empty() { "no couplings".into() } else { list.join(" ") }
    }
}

impl fmt::Display for CatalogEntry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.structure, self.name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(cat: &Catalog, chain: LegChain, want: Admission) -> usize {
        cat.entries().iter().filter(|e| e.structure.chain == chain && e.admission() == Ok(want)).count()
    }

    #[test]
    fn admitted_counts_match_spec() {
        let cat = Catalog::builtin();
        assert_eq!(cat.entries().len(), 385);
        let admitted: Vec<usize> =
            LegChain::ALL.iter().map(|&c| count(&cat, c, Admission::Admitted)).collect();
        assert_eq!(admitted, [18, 16, 36, 63, 63]);
        let check: Vec<usize> =
            LegChain::ALL.iter().map(|&c| count(&cat, c, Admission::NeedsRankCheck)).collect();
        assert_eq!(check, [0, 0, 1, 0, 0]);
        assert_eq!(cat.admitted(LegChain::Ruru).count(), 37);
        let unknown: Vec<_> = cat.entries().iter().filter(|e| e.rank == RankStatus::Unknown).collect();
        assert_eq!(unknown.len(), 1);
        assert_eq!(unknown[0].structure.to_string(), "6-RURU:G5P1");
    }

    #[test]
    fn rank_deficient_rurus() {
        let cat = Catalog::builtin();
        let ruru: Vec<_> = cat
            .entries()
            .iter()
            .filter(|e| e.structure.chain == LegChain::Ruru && e.actuated_joint == 1)
            .collect();
        assert_eq!(ruru.len(), 63);
        let deficient: Vec<_> = ruru.iter().filter(|e| e.rank == RankStatus::Deficient).collect();
        assert_eq!(deficient.len(), 26);
        for e in &ruru {
            let p = e.structure.platform.number();
            let expect_deficient = matches!(p, 1 | 4 | 8) && !(e.structure.base.number() == 5 && p == 1);
            assert_eq!(e.rank == RankStatus::Deficient, expect_deficient, "{e}");
            if expect_deficient {
                assert!(matches!(e.admission(), Err(CatalogError::RankDeficient { .. })));
            }
        }
        // No rank deficiency in the other chains.
        assert!(
            cat.entries()
                .iter()
                .all(|e| e.structure.chain == LegChain::Ruru || e.rank == RankStatus::FullRank)
        );
    }

    #[test]
    fn names_round_trip() {
        let cat = Catalog::builtin();
        for e in cat.entries() {
            assert_eq!(cat.resolve(&e.name).unwrap(), e);
            assert_eq!(cat.resolve(&e.name.to_ascii_lowercase()).unwrap(), e);
            if e.actuated_joint == 1 {
                let short = e.structure.to_string();
                assert_eq!(cat.resolve(&short).unwrap(), e, "{short}");
                assert_eq!(cat.lookup(&e.structure).unwrap(), e);
                let parsed: Structure = short.parse().unwrap();
                assert_eq!(parsed, e.structure);
            }
            // The A-number of the name is the row number, not the actuated joint.
            assert!(e.name.ends_with(&format!("A{}", e.row)));
        }
        let (e, s) = cat.resolve_structure("6-RUS:G6P4").unwrap();
        assert_eq!(e.name, "P6RRRRRR10V6G6P4A1");
        assert!(!s.mirror);
        // RURU:G1P8 has rows A1 (actuated 1) and A2 (actuated 4).
        assert_eq!(cat.resolve("P6RRRRRR5V2G1P8A2").unwrap().actuated_joint, 4);
    }

    #[test]
    fn mirror_variants() {
        let cat = Catalog::builtin();
        for chain in LegChain::ALL {
            let short = format!("6-{chain}:G6P4:mirror");
            let (e, s) = cat.resolve_structure(&short).unwrap();
            assert!(s.mirror && e.structure.base.number() == 6 && !e.structure.mirror);
            assert_eq!(s.to_string(), short);
            assert_eq!(cat.lookup(&s).unwrap(), e);
            let (_, s2) = cat.resolve_structure(&format!("{}:mirror", e.name)).unwrap();
            assert_eq!(s2, s);
        }
        assert!(matches!(cat.resolve("6-RUS:G1P1:mirror"), Err(CatalogError::MirrorNotAllowed { .. })));
        assert!(matches!(
            cat.resolve("P6RRRRRR10V6G1P1A1:mirror"),
            Err(CatalogError::MirrorNotAllowed { .. })
        ));
    }

    #[test]
    fn errors_are_specific() {
        let cat = Catalog::builtin();
        match cat.resolve("6-RRRS:G4P1") {
            Err(e @ CatalogError::CouplingNotDefined { .. }) => {
                let msg = e.to_string();
                assert!(msg.contains("actuated joint 2, 3") && msg.contains("G1P1 G1P4"), "{msg}");
            }
            other => panic!("{other:?}"),
        }
        match cat.resolve("6-RUS:G1P2") {
            Err(CatalogError::CouplingNotDefined { other_actuated, available, .. }) => {
                assert!(other_actuated.is_empty());
                assert!(available.starts_with("G1P1 G1P4 G2P1"), "{available}");
            }
            other => panic!("{other:?}"),
        }
        let e = cat.resolve("P6RRRRRR10V3G4P1A2").unwrap();
        assert!(matches!(e.admission(), Err(CatalogError::NotActuatedFirst { actuated_joint: 2, .. })));
        assert!(matches!(
            cat.resolve("6-RURU:G1P1").unwrap().admission(),
            Err(CatalogError::RankDeficient { .. })
        ));
        for bad in
            ["6-RSS:G1P1", "6-RUS:G10P1", "6-RUS:G1", "hexapod", "P6RRRRRR10V6G6P4", "P6RRRRRR10V6G6P4A9"]
        {
            let err = cat.resolve(bad).unwrap_err();
            assert!(matches!(err, CatalogError::UnknownStructure { .. }), "{bad}: {err:?}");
        }
        let msg = cat.resolve("P6RRRRRR10V6G6P4A9").unwrap_err().to_string();
        assert!(msg.contains("P6RRRRRR10V6G6P4A1"), "{msg}");
        let msg = cat.resolve("6-RUS:G10P1").unwrap_err().to_string();
        assert!(msg.contains("unknown base coupling `G10`") && msg.contains("G9P4"), "{msg}");
        let msg = cat.resolve("6-RUS:G6P9").unwrap_err().to_string();
        assert!(msg.contains("unknown platform coupling `P9`") && msg.contains("G9P4"), "{msg}");
        let msg = cat.resolve("6-RUS:P4").unwrap_err().to_string();
        assert!(msg.contains("not of the form `G<u>P<v>`"), "{msg}");
        let msg = cat.resolve("6-RUS:G1P2").unwrap_err().to_string();
        assert!(
            msg.starts_with("coupling G1P2 is not admitted: it is not defined for 6-RUS; available: G1P1"),
            "{msg}"
        );
    }

    #[test]
    fn catalog_name_grammar() {
        let n = parse_catalog_name("P6RRRRRR10V6G6P4A1").unwrap();
        assert_eq!((n.stem, n.base, n.platform, n.row), ("RRRRRR10V6", 6, 4, 1));
        let n = parse_catalog_name("P6RPRRRR10V3G12P1A33").unwrap();
        assert_eq!((n.stem, n.base, n.platform, n.row), ("RPRRRR10V3", 12, 1, 33));
        for bad in
            ["P6RRRRRRV6G6P4A1", "P6RRRRRR10G6P4A1", "P6RRRRRR10V6G6P4A1x", "P3RRR1V1G1P1A1", "P610V6G1P1A1"]
        {
            assert!(parse_catalog_name(bad).is_none(), "{bad}");
        }
    }

    #[test]
    fn angle_letters_and_parse_errors() {
        let header = HEADER.join(";");
        let text = format!(
            "{header}\n6-RUS;P6RRRRRR10V6G1P1A1;S6RRRRRR10V6;G1;P1;1;0;po\n\
             6-RUS;P6RRRRRR10V6G1P4A1;S6RRRRRR10V6;G1;P4;1;0;ab\n"
        );
        let cat = Catalog::parse(&text).unwrap();
        let e = &cat.entries()[0];
        assert_eq!(e.fixed_alphas.get(2), Some(0.0));
        assert_eq!(e.fixed_alphas.get(4), Some(FRAC_PI_2));
        assert_eq!(e.fixed_alphas.count(), 2);
        assert_eq!(e.admission(), Ok(Admission::Admitted));
        let e = &cat.entries()[1];
        assert_eq!(e.fixed_alphas, FixedAlphas::NONE);
        assert!(matches!(e.admission(), Err(CatalogError::UnsupportedAngleRange { letter: 'b', .. })));
        // Builtin: empty ranges mean all free; no fixed angles anywhere.
        let cat = Catalog::builtin();
        let e = cat.resolve("P6RRRRRR10V3G5P4A1").unwrap();
        assert_eq!(e.alpha_ranges, vec![AlphaRange::Free; 3]);
        assert!(cat.entries().iter().all(|e| e.fixed_alphas.count() == 0));

        for (row, what) in [
            ("6-RUS;P6RRRRRR10V6G1P1A1;S6RRRRRR10V6;G1;P1;1;0;a", "letters"),
            ("6-RUS;P6RRRRRR10V6G1P1A1;S6RRRRRR10V6;G1;P1;1;2;aa", "rank_loss"),
            ("6-RUS;P6RRRRRR10V6G2P1A1;S6RRRRRR10V6;G1;P1;1;0;aa", "does not match"),
            ("6-RUS;P6RRRRRR10V6G1P1A1;S6RRRRRR10V6;G1;P1;0;0;aa", "actuated_joint"),
            ("6-RUS;P6RRRRRR10V6G1P1A1;S6RRRRRR10V6;G1;P1;1;0", "8"),
            ("6-RUS;P6RRRRRR10V6G1P1A1;S6RRRRRR10V6;G1;P1;1;0;ax", "letter"),
        ] {
            let err = Catalog::parse(&format!("{header}\n{row}\n")).unwrap_err();
            assert_eq!(err.line, 2);
            assert!(err.reason.contains(what), "{row}: {err}");
        }
        assert!(Catalog::parse("a;b\n").is_err());
    }
}
