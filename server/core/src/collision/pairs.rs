//! The compiled collision model of one robot: body list and pair list (docs/model.md §6.1, §6.2).
//!
//! **Built per robot, in place.** Which leg capsules exist and which of them share a joint point
//! depends on the particle's MDH lengths (`L_k < 1e-9` m merges points, docs/model.md §1.2), the TCP
//! on `r_P_E` and the sphere radius on `r_p`, so one list per structure would need per-particle
//! masks anyway. [`CollisionModel::rebuild`] instead refills preallocated vectors (capacity for
//! the largest possible model, no reallocation), a few microseconds per particle without heap
//! traffic; the model is then read-only for all samples of that particle. Rebuilding with
//! [`CollisionConfig::enlarged`] gives the §7 re-check model.

use super::bodies::{
    AUX_CAPSULE_RADIUS, Body, BodyGroup, BodyKind, CollisionConfig, CollisionPoints, platform_sphere_radius,
};
use crate::robot::Robot;

/// Largest number of leg capsules: five segments on six legs.
pub const MAX_LEG_LINKS: usize = 30;
/// Largest number of bodies: leg capsules, 12 base, 12 platform capsules, sphere and TCP.
pub const MAX_BODIES: usize = MAX_LEG_LINKS + 12 + 12 + 2;
/// Largest number of inter-leg (and f3) pairs: 15 leg pairs × 5 × 5 capsules.
pub const MAX_INTER_LEG_PAIRS: usize = 15 * 25;
/// Upper bound of the pair count (rules 1–5 of docs/model.md §6.2 on the largest model).
pub const MAX_PAIRS: usize = 6 * 6 + MAX_INTER_LEG_PAIRS + 6 * 4 * 12 + 6 * 5 * 14 + 14 * 12;

/// Which rule of docs/model.md §6.2 created a pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PairKind {
    /// (1) Capsules of the same leg sharing no joint point.
    IntraLeg,
    /// (2) Capsules of different legs (also the f3 pairs).
    InterLeg,
    /// (3) A leg capsule (not the leg's first) and a base body.
    LegBase,
    /// (4) A leg capsule (for P1/P4 not the leg's last) and a platform body.
    LegPlatform,
    /// (5) A platform body and a base body.
    PlatformBase,
}

/// One checked body pair (docs/model.md §6.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pair {
    /// Index of the first body in [`CollisionModel::bodies`].
    pub first: u16,
    /// Index of the second body.
    pub second: u16,
    /// `r₁ + r₂` (m).
    pub radius_sum: f64,
    /// The rule that created the pair.
    pub kind: PairKind,
}

/// Joint-point identities for "shares an endpoint" (docs/model.md §6.2): distinct point m of leg i
/// is `8i + m` (`A_i` = m 0, `B_i` = the last one); then base origin, P and E.
const NODE_BASE: u16 = 48;
const NODE_P: u16 = 49;
const NODE_E: u16 = 50;

/// Body list and pair list of one robot (docs/model.md §6.1, §6.2); see the module documentation.
#[derive(Clone, Debug, PartialEq)]
pub struct CollisionModel {
    /// Leg capsules first (leg-major, bodies k ascending), then base ring, base star, platform
    /// ring, platform star, sphere, TCP.
    pub(super) bodies: Vec<Body>,
    /// Joint-point identities of each body's end points (construction only, kept for tests).
    pub(super) nodes: Vec<[u16; 2]>,
    /// Pairs in rule order 1..5.
    pub(super) pairs: Vec<Pair>,
    /// Number of leg capsules (`bodies[..n_leg_links]`).
    pub(super) n_leg_links: usize,
    /// Range of the inter-leg pairs in `pairs`.
    pub(super) inter_leg: std::ops::Range<usize>,
    /// Per leg capsule: whether it is its leg's last one (shortened at the platform end for f3,
    /// docs/model.md §5.3).
    pub(super) last_link: [bool; MAX_LEG_LINKS],
    /// Leg-link radius `r_c` (m).
    pub(super) link_radius: f64,
}

impl Default for CollisionModel {
    fn default() -> Self {
        Self::new()
    }
}

impl CollisionModel {
    /// Heap bytes of [`Self::new`]: the capacities of the body, node and pair lists.
    pub const HEAP_BYTES: u64 =
        (MAX_BODIES * (size_of::<Body>() + size_of::<[u16; 2]>()) + MAX_PAIRS * size_of::<Pair>()) as u64;

    /// An empty model with capacity for every robot (allocates once; fill with
    /// [`Self::rebuild`]).
    pub fn new() -> Self {
        Self {
            bodies: Vec::with_capacity(MAX_BODIES),
            nodes: Vec::with_capacity(MAX_BODIES),
            pairs: Vec::with_capacity(MAX_PAIRS),
            n_leg_links: 0,
            inter_leg: 0..0,
            last_link: [false; MAX_LEG_LINKS],
            link_radius: 0.0,
        }
    }

    /// The model of `robot` with bodies per `config`.
    pub fn build(robot: &Robot, config: &CollisionConfig) -> Self {
        let mut m = Self::new();
        m.rebuild(robot, config);
        m
    }

    /// Refills the model for `robot` and `config` without reallocating (docs/model.md §6.1, §6.2).
    pub fn rebuild(&mut self, robot: &Robot, config: &CollisionConfig) {
        self.bodies.clear();
        self.nodes.clear();
        self.pairs.clear();
        self.last_link = [false; MAX_LEG_LINKS];
        self.link_radius = config.link_radius;
        self.push_bodies(robot, config);
        self.push_pairs(robot);
        debug_assert!(self.bodies.len() <= MAX_BODIES && self.pairs.len() <= MAX_PAIRS);
    }

    fn push(&mut self, kind: BodyKind, start: usize, end: usize, radius: f64, nodes: [u16; 2]) {
        self.bodies.push(Body { kind, start: start as u8, end: end as u8, radius });
        self.nodes.push(nodes);
    }

    fn push_bodies(&mut self, robot: &Robot, config: &CollisionConfig) {
        // Leg links on the existing segments; distinct point m of leg i is node 8i + m.
        let mut last_node = [0u16; 6];
        for (i, dh) in robot.legs.iter().enumerate() {
            let mut m = 0u16;
            let mut last = None;
            for k in dh.segment_bodies() {
                let node = 8 * i as u16 + m;
                last = Some(self.bodies.len());
                let kind = BodyKind::LegLink { leg: i as u8, body: k as u8 };
                self.push(
                    kind,
                    CollisionPoints::leg(i, k),
                    CollisionPoints::leg(i, k + 1),
                    config.link_radius,
                    [node, node + 1],
                );
                m += 1;
            }
            if let Some(b) = last {
                self.last_link[b] = true;
            }
            last_node[i] = 8 * i as u16 + m;
        }
        self.n_leg_links = self.bodies.len();
        let a_node = |i: usize| 8 * i as u16;
        let r = AUX_CAPSULE_RADIUS;
        if config.base_ring {
            for i in 0..6 {
                let j = (i + 1) % 6;
                let kind = BodyKind::BaseRing { leg: i as u8 };
                self.push(
                    kind,
                    CollisionPoints::leg(i, 0),
                    CollisionPoints::leg(j, 0),
                    r,
                    [a_node(i), a_node(j)],
                );
            }
        }
        if config.base_star {
            for i in 0..6 {
                let kind = BodyKind::BaseStar { leg: i as u8 };
                self.push(kind, CollisionPoints::BASE, CollisionPoints::leg(i, 0), r, [NODE_BASE, a_node(i)]);
            }
        }
        if config.platform_ring {
            for i in 0..6 {
                let j = (i + 1) % 6;
                let kind = BodyKind::PlatformRing { leg: i as u8 };
                let nodes = [last_node[i], last_node[j]];
                self.push(kind, CollisionPoints::coupling(i), CollisionPoints::coupling(j), r, nodes);
            }
        }
        if config.platform_star {
            for i in 0..6 {
                let kind = BodyKind::PlatformStar { leg: i as u8 };
                let nodes = [last_node[i], NODE_P];
                self.push(kind, CollisionPoints::coupling(i), CollisionPoints::PLATFORM, r, nodes);
            }
        }
        if config.platform_sphere {
            let radius = platform_sphere_radius(robot.platform.radius);
            let p = CollisionPoints::PLATFORM;
            self.push(BodyKind::PlatformSphere, p, p, radius, [NODE_P, NODE_P]);
        }
        if config.tcp && robot.t_p_e.pos != nalgebra::Vector3::zeros() {
            self.push(BodyKind::Tcp, CollisionPoints::PLATFORM, CollisionPoints::EE, r, [NODE_P, NODE_E]);
        }
    }

    fn shares_endpoint(&self, a: usize, b: usize) -> bool {
        let (na, nb) = (self.nodes[a], self.nodes[b]);
        na.iter().any(|n| nb.contains(n))
    }

    fn push_pair(&mut self, a: usize, b: usize, kind: PairKind) {
        let radius_sum = self.bodies[a].radius + self.bodies[b].radius;
        self.pairs.push(Pair { first: a as u16, second: b as u16, radius_sum, kind });
    }

    fn push_pairs(&mut self, robot: &Robot) {
        let n = self.bodies.len();
        let links = 0..self.n_leg_links;
        let leg_of = |m: &Self, b: usize| match m.bodies[b].kind {
            BodyKind::LegLink { leg, .. } => leg as usize,
            _ => usize::MAX,
        };
        // Per leg: first and last capsule index (bodies are leg-major).
        let mut first = [usize::MAX; 6];
        let mut last = [usize::MAX; 6];
        for b in links.clone() {
            let i = leg_of(self, b);
            first[i] = first[i].min(b);
            last[i] = b;
        }
        // (1) Intra-leg pairs sharing no joint point.
        for a in links.clone() {
            for b in a + 1..self.n_leg_links {
                if leg_of(self, a) == leg_of(self, b) && !self.shares_endpoint(a, b) {
                    self.push_pair(a, b, PairKind::IntraLeg);
                }
            }
        }
        // (2) All capsule pairs of different legs.
        let start = self.pairs.len();
        for a in links.clone() {
            for b in a + 1..self.n_leg_links {
                if leg_of(self, a) != leg_of(self, b) {
                    self.push_pair(a, b, PairKind::InterLeg);
                }
            }
        }
        self.inter_leg = start..self.pairs.len();
        let is_base = |m: &Self, b: usize| matches!(m.bodies[b].kind.group(), BodyGroup::Base);
        let is_platform = |m: &Self, b: usize| matches!(m.bodies[b].kind.group(), BodyGroup::Platform);
        // (3) Leg capsules except each leg's first against base bodies sharing no joint point.
        for a in links.clone() {
            if first[leg_of(self, a)] == a {
                continue;
            }
            for b in self.n_leg_links..n {
                if is_base(self, b) && !self.shares_endpoint(a, b) {
                    self.push_pair(a, b, PairKind::LegBase);
                }
            }
        }
        // (4) Leg capsules (P1/P4: except each leg's last) against platform bodies sharing no
        // joint point.
        let skip_last = matches!(robot.structure.platform.number(), 1 | 4);
        for a in links {
            if skip_last && last[leg_of(self, a)] == a {
                continue;
            }
            for b in self.n_leg_links..n {
                if is_platform(self, b) && !self.shares_endpoint(a, b) {
                    self.push_pair(a, b, PairKind::LegPlatform);
                }
            }
        }
        // (5) Platform bodies against base bodies.
        for a in self.n_leg_links..n {
            if !is_platform(self, a) {
                continue;
            }
            for b in self.n_leg_links..n {
                if is_base(self, b) {
                    self.push_pair(a, b, PairKind::PlatformBase);
                }
            }
        }
    }

    /// All bodies (leg capsules first, see [`Self::n_leg_links`]).
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// All checked pairs, in rule order (docs/model.md §6.2).
    pub fn pairs(&self) -> &[Pair] {
        &self.pairs
    }

    /// `N_pairs` of the collision measure (docs/model.md §6.3).
    pub fn n_pairs(&self) -> usize {
        self.pairs.len()
    }

    /// Number of leg capsules; they are `bodies()[..n_leg_links()]`.
    pub fn n_leg_links(&self) -> usize {
        self.n_leg_links
    }

    /// The inter-leg pairs (rule 2), which are also the f3 pairs (docs/model.md §5.3), in the order of
    /// [`Self::f3_distances`].
    pub fn inter_leg_pairs(&self) -> &[Pair] {
        &self.pairs[self.inter_leg.clone()]
    }

    /// Index range of the inter-leg pairs within [`Self::pairs`].
    pub fn inter_leg_range(&self) -> std::ops::Range<usize> {
        self.inter_leg.clone()
    }

    /// Leg-link radius `r_c` the model was built with (m).
    pub fn link_radius(&self) -> f64 {
        self.link_radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::case_a::case_a;
    use crate::fixtures::robots::chain_robot;

    fn count(m: &CollisionModel, kind: PairKind) -> usize {
        m.pairs().iter().filter(|p| p.kind == kind).count()
    }

    /// Pair counts per rule (1)..(5) with the default bodies.
    fn counts(m: &CollisionModel) -> [usize; 5] {
        [
            count(m, PairKind::IntraLeg),
            count(m, PairKind::InterLeg),
            count(m, PairKind::LegBase),
            count(m, PairKind::LegPlatform),
            count(m, PairKind::PlatformBase),
        ]
    }

    #[test]
    fn pair_counts_per_chain() {
        // Hand counts with the default bodies: n = capsules per leg, base bodies 12 (ring + star),
        // platform bodies 6 ring + sphere + TCP = 8 (the chain robots have r_P_E ≠ 0).
        // (1) non-adjacent capsules of a leg: 0 (RUS), 1 (others: 1–3, 1–4, 1–5, 1–4) per leg;
        // (2) 15 leg pairs × n²; (3) (n − 1) × 12 per leg; (4) P1/P4: (n − 1) × 8 per leg,
        // else (n − 1) × 8 + 6 (the last capsule meets 4 ring capsules, sphere and TCP);
        // (5) 8 × 12 = 96.
        let cases: [(&str, usize, [usize; 5]); 6] = [
            ("6-RUS:G1P1", 12, [0, 60, 72, 48, 96]),
            ("6-RUS:G6P4", 12, [0, 60, 72, 48, 96]),
            ("6-RRRS:G5P4", 18, [6, 135, 144, 96, 96]),
            ("6-RURU:G2P2", 18, [6, 135, 144, 132, 96]),
            ("6-RUUR:G7P6", 18, [6, 135, 144, 132, 96]),
            ("6-RRUU:G8P8", 18, [6, 135, 144, 132, 96]),
        ];
        for (name, links, expect) in cases {
            let m = CollisionModel::build(&chain_robot(name), &CollisionConfig::default());
            assert_eq!(m.n_leg_links(), links, "{name}");
            assert_eq!(m.bodies().len(), links + 12 + 8, "{name}");
            assert_eq!(counts(&m), expect, "{name}");
            assert_eq!(m.n_pairs(), expect.iter().sum::<usize>());
            assert_eq!(m.inter_leg_pairs().len(), expect[1]);
            assert!(m.inter_leg_pairs().iter().all(|p| p.kind == PairKind::InterLeg));
        }
    }

    #[test]
    fn intra_leg_pairs_are_the_spec_ones() {
        let expect = [
            ("6-RRRS:G2P1", (1, 3)),
            ("6-RURU:G2P2", (1, 4)),
            ("6-RUUR:G1P8", (1, 5)),
            ("6-RRUU:G3P3", (1, 4)),
        ];
        for (name, (k1, k2)) in expect {
            let m = CollisionModel::build(&chain_robot(name), &CollisionConfig::default());
            for p in m.pairs().iter().filter(|p| p.kind == PairKind::IntraLeg) {
                let (a, b) = (m.bodies()[p.first as usize].kind, m.bodies()[p.second as usize].kind);
                let (BodyKind::LegLink { leg: la, body: ka }, BodyKind::LegLink { leg: lb, body: kb }) =
                    (a, b)
                else {
                    panic!("{name}: intra-leg pair of non-links");
                };
                assert_eq!((la, ka as usize, kb as usize), (lb, k1, k2), "{name}");
            }
        }
    }

    #[test]
    fn case_a_pairwise_p4_model() {
        // 6-RUS:G6P4 with r_P_E = 0 and r_p = 51.96 mm: no TCP, sphere of radius 0.
        // Bodies 12 + 12 + 6 ring + sphere = 31; pairs 60 + 72 + 6·(6 + 1) + 7·12 = 258.
        let m = CollisionModel::build(&case_a(), &CollisionConfig::default());
        assert_eq!(m.bodies().len(), 31);
        assert_eq!(counts(&m), [0, 60, 72, 42, 84]);
        assert!(m.bodies().iter().all(|b| b.kind != BodyKind::Tcp));
        let sphere = m.bodies().iter().find(|b| b.kind == BodyKind::PlatformSphere).unwrap();
        assert_eq!((sphere.radius, sphere.start, sphere.end), (0.0, 48, 48));
        // The leg's first capsule (touching A_i) never meets a base body; the last one (touching
        // B_i) never meets a platform body for P4.
        for p in m.pairs() {
            let a = m.bodies()[p.first as usize];
            if let BodyKind::LegLink { body, .. } = a.kind {
                match p.kind {
                    PairKind::LegBase => assert_eq!(body, 3),
                    PairKind::LegPlatform => assert_eq!(body, 1),
                    _ => {}
                }
            }
        }
    }

    #[test]
    fn toggles_and_shared_endpoints() {
        // 6-RURU:G2P2 (not P1/P4) with the platform star on: the last capsule of leg i shares B_i
        // with ring capsules i−1, i and star i, so it meets 4 ring + 5 star + sphere + TCP = 11
        // platform bodies; the others meet all 6 + 6 + 2 = 14.
        let config = CollisionConfig { platform_star: true, ..CollisionConfig::default() };
        let m = CollisionModel::build(&chain_robot("6-RURU:G2P2"), &config);
        assert_eq!(count(&m, PairKind::LegPlatform), 6 * (2 * 14 + 11));
        assert_eq!(count(&m, PairKind::PlatformBase), 14 * 12);
        // Radii: links r_c, auxiliary capsules 10 mm; pair radius sums follow.
        let bigger = CollisionModel::build(&chain_robot("6-RURU:G2P2"), &config.enlarged(0.06));
        for (p, q) in m.pairs().iter().zip(bigger.pairs()) {
            let links = [p.first, p.second].iter().filter(|&&b| (b as usize) < m.n_leg_links()).count();
            assert!((q.radius_sum - p.radius_sum - links as f64 * 0.02).abs() < 1e-15);
        }
        // Everything off except the legs.
        let legs_only = CollisionConfig {
            base_ring: false,
            base_star: false,
            platform_ring: false,
            platform_star: false,
            platform_sphere: false,
            tcp: false,
            ..config
        };
        let m = CollisionModel::build(&chain_robot("6-RURU:G2P2"), &legs_only);
        assert_eq!(counts(&m), [6, 135, 0, 0, 0]);
    }

    #[test]
    fn vanishing_segment_merges_points() {
        // 6-RRRS with a3 = d3 = 0: segment 2 vanishes, capsules 1 and 3 then share O2 = O3 and
        // the intra-leg pair disappears; 2 capsules per leg remain.
        let mut robot = chain_robot("6-RRRS:G2P1");
        for leg in robot.legs.iter_mut() {
            leg.a[2] = 0.0;
            leg.d[2] = 0.0;
        }
        let m = CollisionModel::build(&robot, &CollisionConfig::default());
        assert_eq!(m.n_leg_links(), 12);
        assert_eq!(counts(&m), [0, 60, 72, 48, 96]);
    }

    #[test]
    fn rebuild_reuses_capacity() {
        let mut m = CollisionModel::new();
        let (cap_b, cap_p) = (m.bodies.capacity(), m.pairs.capacity());
        for name in ["6-RRRS:G5P4", "6-RUS:G1P1", "6-RRUU:G8P8"] {
            let config = CollisionConfig { platform_star: true, ..CollisionConfig::default() };
            m.rebuild(&chain_robot(name), &config);
            assert_eq!((m.bodies.capacity(), m.pairs.capacity()), (cap_b, cap_p));
            assert_eq!(m, CollisionModel::build(&chain_robot(name), &config));
        }
        // Each leg's last capsule is marked for the f3 shortening.
        m.rebuild(&chain_robot("6-RUS:G1P1"), &CollisionConfig::default());
        let expect: Vec<bool> = (0..MAX_LEG_LINKS).map(|b| b < 12 && b % 2 == 1).collect();
        assert_eq!(m.last_link.to_vec(), expect);
    }
}
