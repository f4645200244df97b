//! The five leg chains as modified-DH tables (docs/model.md §1.2).
//!
//! `T_{j−1,j}(q_j) = Rx(α_j)·Tx(a_j)·Rz(q_j)·Tz(d_j)`; rows that the table fixes
//! are constants, the others are the free kinematic parameters `pkin`.

use std::f64::consts::FRAC_PI_2;
use std::fmt;
use std::str::FromStr;

/// One of the five supported leg chains (docs/model.md §1.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LegChain {
    /// 6-RUS, SerRobLib `S6RRRRRR10V6`.
    Rus,
    /// 6-RRRS, SerRobLib `S6RRRRRR10V3`.
    Rrrs,
    /// 6-RURU, SerRobLib `S6RRRRRR5V2`.
    Ruru,
    /// 6-RUUR, SerRobLib `S6RRRRRR6V2`.
    Ruur,
    /// 6-RRUU, SerRobLib `S6RRRRRR8V2`.
    Rruu,
}

/// Which MDH quantity a free parameter sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DhKind {
    /// Link length `a_j` (m).
    A,
    /// Twist `α_j` (rad).
    Alpha,
    /// Offset `d_j` (m).
    D,
}

/// A free MDH parameter: kind and 1-based joint index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DhParam {
    /// The quantity.
    pub kind: DhKind,
    /// Joint index j = 1..6.
    pub joint: usize,
}

impl DhParam {
    /// The conventional name: `a2`, `alpha4`, `d1`.
    pub fn name(&self) -> String {
        let k = match self.kind {
            DhKind::A => "a",
            DhKind::Alpha => "alpha",
            DhKind::D => "d",
        };
        format!("{k}{}", self.joint)
    }
}

/// Mechanical kind of a joint coordinate (docs/model.md §1.2 "kinds").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Actuated revolute joint (joint 1).
    Actuated,
    /// Passive revolute joint.
    Revolute,
    /// One of the two coordinates of a universal joint.
    Universal,
    /// One of the first two coordinates of a spherical joint.
    Spherical,
    /// The last (unlimited) coordinate of a spherical joint.
    SphericalLast,
}

const fn p(kind: DhKind, joint: usize) -> DhParam {
    DhParam { kind, joint }
}

use DhKind::{A, Alpha, D};
use JointKind::{Actuated as Ra, Revolute as R, Spherical as S, SphericalLast as Sx, Universal as U};

/// A fixed MDH entry or a free one.
#[derive(Clone, Copy)]
enum Entry {
    Fixed(f64),
    Free,
}

use Entry::{Fixed, Free};

/// `(α_j, a_j, d_j)` of one row.
type Row = [Entry; 3];

const PERP: Row = [Fixed(FRAC_PI_2), Fixed(0.0), Fixed(0.0)];
const BASE_ROW: Row = [Fixed(0.0), Fixed(0.0), Free];
const FREE_ROW: Row = [Free, Free, Free];
const PLANAR_ROW: Row = [Fixed(0.0), Free, Free];

impl LegChain {
    /// All chains in catalog order.
    pub const ALL: [LegChain; 5] = [Self::Rus, Self::Rrrs, Self::Ruru, Self::Ruur, Self::Rruu];

    /// Short name, e.g. `RUS`.
    pub const fn short_name(self) -> &'static str {
        match self {
            Self::Rus => "RUS",
            Self::Rrrs => "RRRS",
            Self::Ruru => "RURU",
            Self::Ruur => "RUUR",
            Self::Rruu => "RRUU",
        }
    }

    /// SerRobLib name of the serial leg, e.g. `S6RRRRRR10V6`.
    pub const fn serroblib_name(self) -> &'static str {
        match self {
            Self::Rus => "S6RRRRRR10V6",
            Self::Rrrs => "S6RRRRRR10V3",
            Self::Ruru => "S6RRRRRR5V2",
            Self::Ruur => "S6RRRRRR6V2",
            Self::Rruu => "S6RRRRRR8V2",
        }
    }

    const fn rows(self) -> [Row; 6] {
        match self {
            Self::Rus => [BASE_ROW, FREE_ROW, PERP, FREE_ROW, PERP, PERP],
            Self::Rrrs => [BASE_ROW, FREE_ROW, FREE_ROW, FREE_ROW, PERP, PERP],
            Self::Ruru => [BASE_ROW, FREE_ROW, PERP, PLANAR_ROW, PLANAR_ROW, PERP],
            Self::Ruur => [BASE_ROW, FREE_ROW, PERP, PLANAR_ROW, PERP, PLANAR_ROW],
            Self::Rruu => [BASE_ROW, FREE_ROW, FREE_ROW, PERP, PLANAR_ROW, PERP],
        }
    }

    /// Joint kinds j = 1..6.
    pub const fn joint_kinds(self) -> [JointKind; 6] {
        match self {
            Self::Rus => [Ra, U, U, S, S, Sx],
            Self::Rrrs => [Ra, R, R, S, S, Sx],
            Self::Ruru => [Ra, U, U, R, U, U],
            Self::Ruur => [Ra, U, U, U, U, R],
            Self::Rruu => [Ra, R, U, U, U, U],
        }
    }

    /// The free parameters in `pkin` order: a's, then α's, then d's, each by joint
    /// (includes `d1`, which synthesis never optimizes).
    pub fn pkin(self) -> &'static [DhParam] {
        const RUS: [DhParam; 7] = [p(A, 2), p(A, 4), p(Alpha, 2), p(Alpha, 4), p(D, 1), p(D, 2), p(D, 4)];
        const RRRS: [DhParam; 10] = [
            p(A, 2),
            p(A, 3),
            p(A, 4),
            p(Alpha, 2),
            p(Alpha, 3),
            p(Alpha, 4),
            p(D, 1),
            p(D, 2),
            p(D, 3),
            p(D, 4),
        ];
        const RURU: [DhParam; 8] =
            [p(A, 2), p(A, 4), p(A, 5), p(Alpha, 2), p(D, 1), p(D, 2), p(D, 4), p(D, 5)];
        const RUUR: [DhParam; 8] =
            [p(A, 2), p(A, 4), p(A, 6), p(Alpha, 2), p(D, 1), p(D, 2), p(D, 4), p(D, 6)];
        const RRUU: [DhParam; 9] =
            [p(A, 2), p(A, 3), p(A, 5), p(Alpha, 2), p(Alpha, 3), p(D, 1), p(D, 2), p(D, 3), p(D, 5)];
        match self {
            Self::Rus => &RUS,
            Self::Rrrs => &RRRS,
            Self::Ruru => &RURU,
            Self::Ruur => &RUUR,
            Self::Rruu => &RRUU,
        }
    }

    /// Number of optimized MDH parameters (`pkin` without `d1`, docs/model.md §1.2 `n_DH`).
    pub fn n_dh(self) -> usize {
        self.pkin().len() - 1
    }

    /// Builds the numeric MDH table from `pkin` values (same order as [`LegChain::pkin`]).
    ///
    /// # Panics
    /// If `pkin.len()` differs from `self.pkin().len()` (a programming error).
    pub fn mdh(self, pkin: &[f64]) -> LegDh {
        let params = self.pkin();
        assert_eq!(pkin.len(), params.len(), "pkin length of {self}");
        let value = |kind: DhKind, j: usize| {
            params.iter().position(|q| q.kind == kind && q.joint == j).map(|i| pkin[i])
        };
        let mut dh = LegDh::default();
        for (j, row) in self.rows().iter().enumerate() {
            let get = |e: Entry, kind: DhKind| match e {
                Fixed(v) => v,
                Free => value(kind, j + 1).expect("free MDH entry has a pkin parameter"),
            };
            dh.alpha[j] = get(row[0], Alpha);
            dh.a[j] = get(row[1], A);
            dh.d[j] = get(row[2], D);
        }
        dh
    }
}

impl fmt::Display for LegChain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.short_name())
    }
}

/// Error for an unknown leg-chain name.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown leg chain `{0}` (expected RUS, RRRS, RURU, RUUR, RRUU or a SerRobLib name)")]
pub struct UnknownChain(pub String);

impl FromStr for LegChain {
    type Err = UnknownChain;

    /// Accepts `RUS`, `6-RUS` or the SerRobLib name `S6RRRRRR10V6` (case-insensitive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim().to_ascii_uppercase();
        let t = t.strip_prefix("6-").unwrap_or(&t);
        Self::ALL
            .into_iter()
            .find(|c| c.short_name() == t || c.serroblib_name() == t)
            .ok_or_else(|| UnknownChain(s.to_string()))
    }
}

/// Numeric MDH table of one leg (rad, m), rows j = 1..6 at index j − 1.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LegDh {
    /// Twists `α_j` (rad).
    pub alpha: [f64; 6],
    /// Lengths `a_j` (m).
    pub a: [f64; 6],
    /// Offsets `d_j` (m).
    pub d: [f64; 6],
}

/// Below this length (m) a segment does not exist and its end points merge (docs/model.md §1.2).
pub const MIN_SEGMENT_LENGTH: f64 = 1e-9;

impl LegDh {
    /// The same table with all d-parameters negated (mirrored leg, docs/model.md §1.5).
    pub fn mirrored(&self) -> LegDh {
        LegDh { d: self.d.map(|v| -v), ..*self }
    }

    /// Segment length `L_k = √(a_{k+1}² + d_{k+1}²)` of body k = 1..5 (m); body 6 has none.
    pub fn segment_length(&self, k: usize) -> f64 {
        debug_assert!((1..=5).contains(&k));
        self.a[k].hypot(self.d[k])
    }

    /// Segment vector `r_k = [a_{k+1}, −d_{k+1} sin α_{k+1}, d_{k+1} cos α_{k+1}]` of body k in
    /// frame k (m, docs/model.md §1.2).
    pub fn segment_vector(&self, k: usize) -> nalgebra::Vector3<f64> {
        let (s, c) = self.alpha[k].sin_cos();
        nalgebra::Vector3::new(self.a[k], -self.d[k] * s, self.d[k] * c)
    }

    /// Bodies k = 1..5 that carry a segment (`L_k ≥ 1e-9` m).
    pub fn segment_bodies(&self) -> impl Iterator<Item = usize> + '_ {
        (1..=5).filter(|&k| self.segment_length(k) >= MIN_SEGMENT_LENGTH)
    }

    /// Reach `L_leg = Σ L_k` (m).
    pub fn reach(&self) -> f64 {
        (1..=5).map(|k| self.segment_length(k)).sum()
    }

    /// Frame indices of the distinct joint points `A = O_0, …, B = O_6`: frame 0, then
    /// the end frame `k + 1` of every segment body k, in chain order (docs/model.md §1.2).
    /// Returns the indices and their count.
    pub fn distinct_points(&self) -> ([usize; 7], usize) {
        let mut idx = [0usize; 7];
        let mut n = 1;
        for k in self.segment_bodies() {
            idx[n] = k + 1;
            n += 1;
        }
        (idx, n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_match_spec() {
        let n: Vec<usize> = LegChain::ALL.iter().map(|c| c.n_dh()).collect();
        assert_eq!(n, [6, 9, 7, 7, 8]);
    }

    #[test]
    fn parse_names() {
        assert_eq!("6-rus".parse::<LegChain>().unwrap(), LegChain::Rus);
        assert_eq!("S6RRRRRR8V2".parse::<LegChain>().unwrap(), LegChain::Rruu);
        assert!("RSS".parse::<LegChain>().is_err());
    }

    #[test]
    fn segment_bodies_and_points_of_generic_legs() {
        // Generic nonzero parameters: segment bodies and distinct points as in docs/model.md §1.2.
        let expect: [(&[usize], &[usize]); 5] = [
            (&[1, 3], &[0, 2, 4]),
            (&[1, 2, 3], &[0, 2, 3, 4]),
            (&[1, 3, 4], &[0, 2, 4, 5]),
            (&[1, 3, 5], &[0, 2, 4, 6]),
            (&[1, 2, 4], &[0, 2, 3, 5]),
        ];
        for (chain, (bodies, points)) in LegChain::ALL.into_iter().zip(expect) {
            let pkin: Vec<f64> = chain
                .pkin()
                .iter()
                .map(|q| if q.kind == DhKind::D && q.joint == 1 { 0.0 } else { 0.3 })
                .collect();
            let dh = chain.mdh(&pkin);
            assert_eq!(dh.segment_bodies().collect::<Vec<_>>(), bodies, "{chain}");
            let (idx, n) = dh.distinct_points();
            assert_eq!(&idx[..n], points, "{chain}");
        }
    }
}
