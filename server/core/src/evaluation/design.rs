//! Link-strength design optimization (docs/model.md §7): the deterministic section search of
//! §7.2 and the affine section decomposition of §7.3.
//!
//! The search only sees two caller callbacks, so it is independent of how the dynamics
//! and the collision re-check are evaluated:
//! * `stress_ratio(section, precision)` = `f_ms/f_lim` with the dynamics re-evaluated for the
//!   link masses of `section` (docs/model.md §3.5; e.g. from a [`SectionAffine`] decomposition);
//!   with [`StressPrecision::Feasibility`] a ratio above [`MAX_STRESS_RATIO`] may be any value
//!   above it (the search only needs to know that the section is infeasible);
//! * `collision_measure(section)` = the §6 measure `c` with the link capsules enlarged to
//!   `max(r_c, D/2 + 10 mm)` over the IK points and the trajectory; `c = 0` means free.
//!
//! Either callback signals a failed evaluation by returning NaN (→ `design_error`).

use std::ops::{Add, Mul};

use crate::dynamics::{TubeCoefficients, TubeSection};

/// Upper bound of the outer diameter `D` (m, docs/model.md §7.1).
pub const MAX_OUTER_DIAMETER: f64 = 0.080;

/// Spacing of the diameter grid `D_j = D₀ + j·1 mm` (m, docs/model.md §7.2).
pub const DIAMETER_STEP: f64 = 0.001;

/// Resolution of the wall-thickness bisection (m, 0.01 mm, docs/model.md §7.2).
pub const THICKNESS_RESOLUTION: f64 = 1e-5;

/// Capacity of the diameter grid: `D₀ ≥ 0` with the docs/model.md §7 constants gives ≤ 81 points;
/// points beyond are not searched.
pub const MAX_GRID_POINTS: usize = 81;

/// Largest admissible stress ratio `f_ms/f_lim` (docs/model.md §7.1: `f_ms ≤ f_lim`).
pub const MAX_STRESS_RATIO: f64 = 1.0;

/// Settings of the section search (docs/model.md §7.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesignSearch {
    /// The model's default section: `D₀` is the smallest diameter, `e₀` the smallest wall.
    pub initial: TubeSection,
    /// Largest grid diameter (m).
    pub max_outer_diameter: f64,
    /// Diameter grid spacing (m).
    pub diameter_step: f64,
    /// Bisection stops when the wall-thickness bracket is at most this wide (m).
    pub thickness_resolution: f64,
}

impl Default for DesignSearch {
    /// The docs/model.md §7 search from [`TubeSection::DEFAULT`].
    fn default() -> Self {
        Self::new(TubeSection::DEFAULT)
    }
}

/// Callback evaluations spent by one search.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DesignEvaluations {
    /// Calls of `stress_ratio`.
    pub stress: usize,
    /// Calls of `collision_measure`.
    pub collision: usize,
}

/// Result of the section search (docs/model.md §7.2 step 3, §5.2 codes 2, 4, 5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DesignOutcome {
    /// The lightest feasible section that passes the self-collision re-check.
    Feasible {
        /// The chosen section.
        section: TubeSection,
        /// `f_ms/f_lim` evaluated at exactly `section` (≤ 1).
        stress_ratio: f64,
        /// Callback calls spent.
        evaluations: DesignEvaluations,
    },
    /// No grid diameter is feasible even as a solid rod → `design_yield_strength`.
    YieldStrength {
        /// Best achievable ratio: `min_j f_ms/f_lim(D_j, e = D_j/2)` (> 1).
        r_min: f64,
    },
    /// Every feasible section collides → `design_self_collision`.
    SelfCollision {
        /// The §6 measure of the lightest feasible section.
        c: f64,
    },
    /// A callback returned NaN → `design_error`.
    Error,
}

/// What the search needs from one `stress_ratio` call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StressPrecision {
    /// The exact ratio `f_ms/f_lim`.
    Exact,
    /// The exact ratio if it is at most [`MAX_STRESS_RATIO`]; otherwise any value above it (a
    /// caller may stop at the first sample that exceeds the limit). NaN still for a NaN ratio.
    Feasibility,
}

/// The stress callback returned NaN.
struct NanRatio;

/// A feasible grid point: its minimal section and the stress ratio there.
#[derive(Clone, Copy)]
struct Candidate {
    section: TubeSection,
    stress_ratio: f64,
    area: f64,
}

impl DesignSearch {
    /// The docs/model.md §7.2 search starting from `initial` (the model's `D₀`, `e₀`).
    pub const fn new(initial: TubeSection) -> Self {
        DesignSearch {
            initial,
            max_outer_diameter: MAX_OUTER_DIAMETER,
            diameter_step: DIAMETER_STEP,
            thickness_resolution: THICKNESS_RESOLUTION,
        }
    }

    /// Number of grid diameters: `D_j ≤ D_max` (1e-9 steps of slack against rounding), at
    /// least `D₀` itself, at most [`MAX_GRID_POINTS`].
    pub fn grid_len(&self) -> usize {
        let span = (self.max_outer_diameter - self.initial.outer_diameter) / self.diameter_step;
        // NaN and negative spans give the single point D₀; `as` saturates.
        let steps = if span >= 0.0 { (span + 1e-9).floor() as usize } else { 0 };
        steps.saturating_add(1).min(MAX_GRID_POINTS)
    }

    /// Grid diameter `D_j = D₀ + j·ΔD` (m), computed without accumulation.
    #[inline]
    pub fn grid_diameter(&self, j: usize) -> f64 {
        self.initial.outer_diameter + j as f64 * self.diameter_step
    }

    /// Runs the search (docs/model.md §7.2):
    /// 1. per grid diameter `D_j`: `stress_ratio` at the solid rod `e = D_j/2`; above 1 →
    ///    `D_j` infeasible. Otherwise at `e₀` (feasible → `e₀`), else bisection on
    ///    `[e₀, D_j/2]` until the bracket is ≤ 0.01 mm; the result is the feasible end of the
    ///    bracket, whose ratio was evaluated at exactly that section (stress falls
    ///    monotonically with e; without monotonicity the result is still feasible).
    /// 2. feasible sections by area `A = π(R_o² − R_i²)` (∝ link mass), ties by smaller D;
    ///    the first with `collision_measure = 0` wins (collision calls stop there).
    /// 3. none feasible → [`DesignOutcome::YieldStrength`]; all collide →
    ///    [`DesignOutcome::SelfCollision`]; any NaN → [`DesignOutcome::Error`] at once.
    ///
    /// Deterministic and allocation-free. With the docs/model.md §7 constants from the default section
    /// it costs ≤ 54·13 stress calls.
    ///
    /// The solid rods are evaluated [`StressPrecision::Exact`] (their ratio is `r_min`), the
    /// walls of the bisection [`StressPrecision::Feasibility`].
    pub fn run<S, C>(&self, mut stress_ratio: S, mut collision_measure: C) -> DesignOutcome
    where
        S: FnMut(&TubeSection, StressPrecision) -> f64,
        C: FnMut(&TubeSection) -> f64,
    {
        let mut evaluations = DesignEvaluations::default();
        let mut stress = |section: &TubeSection, precision: StressPrecision| {
            evaluations.stress += 1;
            let r = stress_ratio(section, precision);
            if r.is_nan() { Err(NanRatio) } else { Ok(r) }
        };
        let empty = Candidate { section: self.initial, stress_ratio: f64::NAN, area: f64::NAN };
        let mut candidates = [empty; MAX_GRID_POINTS];
        let mut n = 0;
        let mut r_min = f64::INFINITY;
        for j in 0..self.grid_len() {
            let d = self.grid_diameter(j);
            match self.minimal_thickness(d, &mut stress) {
                Err(NanRatio) => return DesignOutcome::Error,
                Ok(Err(ratio_solid)) => r_min = r_min.min(ratio_solid),
                Ok(Ok(candidate)) => {
                    candidates[n] = candidate;
                    n += 1;
                }
            }
        }
        if n == 0 {
            return DesignOutcome::YieldStrength { r_min };
        }
        let candidates = &mut candidates[..n];
        // Areas are finite and D distinct, so the order is total and the sort deterministic.
        candidates.sort_unstable_by(|a, b| {
            a.area.total_cmp(&b.area).then(a.section.outer_diameter.total_cmp(&b.section.outer_diameter))
        });
        let mut lightest_c = None;
        for candidate in candidates.iter() {
            evaluations.collision += 1;
            let c = collision_measure(&candidate.section);
            if c.is_nan() {
                return DesignOutcome::Error;
            }
            if c > 0.0 {
                lightest_c.get_or_insert(c);
            } else {
                return DesignOutcome::Feasible {
                    section: candidate.section,
                    stress_ratio: candidate.stress_ratio,
                    evaluations,
                };
            }
        }
        DesignOutcome::SelfCollision { c: lightest_c.unwrap_or(0.0) }
    }

    /// Minimal feasible wall of diameter `d`: `Ok(Ok(candidate))`, or `Ok(Err(r))` with the
    /// ratio `r > 1` of the solid rod if `d` is infeasible.
    fn minimal_thickness(
        &self,
        d: f64,
        stress: &mut impl FnMut(&TubeSection, StressPrecision) -> Result<f64, NanRatio>,
    ) -> Result<Result<Candidate, f64>, NanRatio> {
        let section = |e: f64| TubeSection { outer_diameter: d, wall_thickness: e };
        let candidate = |e: f64, stress_ratio: f64| {
            let section = section(e);
            Candidate { section, stress_ratio, area: section.area() }
        };
        let solid = 0.5 * d;
        let mut hi = (solid, stress(&section(solid), StressPrecision::Exact)?);
        if hi.1 > MAX_STRESS_RATIO {
            return Ok(Err(hi.1));
        }
        let mut lo = self.initial.wall_thickness.min(solid);
        if lo < solid {
            let r = stress(&section(lo), StressPrecision::Feasibility)?;
            if r <= MAX_STRESS_RATIO {
                return Ok(Ok(candidate(lo, r)));
            }
            // Invariant: `lo` infeasible, `hi.0` feasible with ratio `hi.1`.
            while hi.0 - lo > self.thickness_resolution {
                let mid = lo + 0.5 * (hi.0 - lo);
                if !(mid > lo && mid < hi.0) {
                    break; // bracket at the floating-point resolution
                }
                let r = stress(&section(mid), StressPrecision::Feasibility)?;
                if r <= MAX_STRESS_RATIO {
                    hi = (mid, r);
                } else {
                    lo = mid;
                }
            }
        }
        Ok(Ok(candidate(hi.0, hi.1)))
    }
}

/// `λ = 1 kg/m, κ = 0`: the unit mass-per-length direction of [`SectionAffine`].
pub const UNIT_MASS_PER_LENGTH: TubeCoefficients =
    TubeCoefficients { mass_per_length: 1.0, radial_per_length: 0.0 };

/// `λ = 0, κ = 1 kg·m`: the unit radial direction of [`SectionAffine`].
pub const UNIT_RADIAL_PER_LENGTH: TubeCoefficients =
    TubeCoefficients { mass_per_length: 0.0, radial_per_length: 1.0 };

/// A quantity affine in the tube line densities (docs/model.md §7.3):
/// `x(λ, κ) = x₀ + λ·x_λ + κ·x_κ` with `λ = ρA`, `κ = ρA(R_o² + R_i²)`
/// ([`TubeSection::coefficients`]).
///
/// Every inertial parameter of the links and of the P → E tube is linear in (λ, κ)
/// (`tube_inertia`), the disc and the payload are constant, and inverse dynamics, the
/// projection to the actuators and the cut wrenches are linear in the inertial parameters
/// for given kinematics. So per sample `τ = τ₀ + λτ_λ + κτ_κ` (likewise `F_x`, `τ_a` and the
/// cut wrenches), and a section change costs one 3-term combination instead of a dynamics
/// pass. Nonlinear results (the stress `‖f‖/A + ‖n‖/W`, norms, maxima) must be formed after
/// the combination. `T` is any linear quantity: `f64`, `Vector6`, `Wrench`, `BodyInertia`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SectionAffine<T> {
    /// `x₀`: the section-independent part (platform disc, payload).
    pub fixed: T,
    /// `x_λ`: change per unit `λ` (per kg/m).
    pub per_mass: T,
    /// `x_κ`: change per unit `κ` (per kg·m).
    pub per_radial: T,
}

impl<T: Copy + Add<Output = T> + Mul<f64, Output = T>> SectionAffine<T> {
    /// The decomposition of a quantity `f` that is affine in the tube coefficients, from
    /// three evaluations: `f(0)`, `f(e_λ) − f(0)`, `f(e_κ) − f(0)`.
    pub fn from_fn(mut f: impl FnMut(&TubeCoefficients) -> T) -> Self {
        let fixed = f(&TubeCoefficients::ZERO);
        SectionAffine {
            fixed,
            per_mass: f(&UNIT_MASS_PER_LENGTH) + fixed * -1.0,
            per_radial: f(&UNIT_RADIAL_PER_LENGTH) + fixed * -1.0,
        }
    }

    /// `x₀ + λ·x_λ + κ·x_κ` for the line densities `tube`.
    #[inline]
    pub fn at(&self, tube: &TubeCoefficients) -> T {
        self.fixed + self.per_mass * tube.mass_per_length + self.per_radial * tube.radial_per_length
    }

    /// The quantity for `section` in a material of density `density` (kg/m³).
    #[inline]
    pub fn at_section(&self, section: &TubeSection, density: f64) -> T {
        self.at(&section.coefficients(density))
    }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;
    use std::f64::consts::PI;

    use nalgebra::{Vector3, Vector6};

    use super::*;
    use crate::dynamics::{
        BodyInertia, InertialModel, LegState, leg_inertia, leg_inverse_dynamics, platform_inertia,
    };
    use crate::math::{Pose, rot_x};
    use crate::robot::LegChain;

    const E0: f64 = 0.005 / 3.0;

    /// Pure-bending model `f_ms/f_lim = W*/W(D, e)`: stress falls strictly with e.
    fn bending(w_star: f64) -> impl Fn(&TubeSection) -> f64 {
        move |s: &TubeSection| w_star / s.section_modulus()
    }

    /// [`bending`] as a stress callback that answers every precision exactly.
    fn bending_exact(w_star: f64) -> impl Fn(&TubeSection, StressPrecision) -> f64 {
        move |s: &TubeSection, _| bending(w_star)(s)
    }

    /// Analytic minimal wall of diameter `d` for `W ≥ W*`, clamped to `e₀`; `None` if even
    /// the solid rod is too weak. `W = π(R_o⁴ − R_i⁴)/(4R_o)` gives `R_i⁴ = R_o⁴ − 4R_oW*/π`.
    fn analytic_wall(d: f64, w_star: f64) -> Option<f64> {
        let ro = 0.5 * d;
        let ri4 = ro.powi(4) - 4.0 * ro * w_star / PI;
        (ri4 >= 0.0).then(|| (ro - ri4.powf(0.25)).max(E0))
    }

    fn area(d: f64, e: f64) -> f64 {
        TubeSection { outer_diameter: d, wall_thickness: e }.area()
    }

    #[test]
    fn grid_follows_the_spec() {
        let s = DesignSearch::default();
        assert_eq!(s.grid_len(), 54); // 26.667 … 79.667 mm
        assert_eq!(s.grid_diameter(0), TubeSection::DEFAULT.outer_diameter);
        assert!(
            s.grid_diameter(53) <= MAX_OUTER_DIAMETER
                && s.grid_diameter(53) + DIAMETER_STEP > MAX_OUTER_DIAMETER
        );
        // Exact endpoint included; degenerate ranges keep D₀; NaN does not panic.
        let exact = DesignSearch::new(TubeSection { outer_diameter: 0.030, wall_thickness: 0.002 });
        assert_eq!(exact.grid_len(), 51);
        let above = DesignSearch::new(TubeSection { outer_diameter: 0.090, wall_thickness: 0.002 });
        assert_eq!(above.grid_len(), 1);
        let nan = DesignSearch::new(TubeSection { outer_diameter: f64::NAN, wall_thickness: 0.002 });
        assert_eq!(nan.grid_len(), 1);
        assert_eq!(nan.run(bending_exact(1e-6), |_| 0.0), DesignOutcome::Error);
    }

    #[test]
    fn finds_the_analytic_optimum_on_the_grid() {
        // W* = 3e-6 m³: the small diameters fail even solid; the optimum is where the
        // analytic wall reaches e₀ (interior in D).
        let w_star = 3e-6;
        let search = DesignSearch::default();
        let mut best: Option<(f64, f64, f64)> = None;
        for j in 0..search.grid_len() {
            let d = search.grid_diameter(j);
            if let Some(e) = analytic_wall(d, w_star) {
                let a = area(d, e);
                if best.is_none_or(|(ba, _, _)| a < ba) {
                    best = Some((a, d, e));
                }
            }
        }
        let (_, d_opt, e_opt) = best.unwrap();
        assert!(d_opt > 0.04 && d_opt < 0.06 && e_opt == E0, "optimum {d_opt} {e_opt}");
        let calls = Cell::new(0);
        let ratio = bending(w_star);
        let outcome = search.run(
            |s, _| {
                calls.set(calls.get() + 1);
                ratio(s)
            },
            |_| 0.0,
        );
        let DesignOutcome::Feasible { section, stress_ratio, evaluations } = outcome else {
            panic!("{outcome:?}")
        };
        assert_eq!(section, TubeSection { outer_diameter: d_opt, wall_thickness: E0 });
        assert_eq!(stress_ratio, ratio(&section));
        assert!(stress_ratio <= 1.0);
        assert_eq!(evaluations, DesignEvaluations { stress: calls.get(), collision: 1 });
        // ≤ 1 solid + 1 e₀ + ⌈log₂((D/2 − e₀)/0.01 mm)⌉ ≤ 12 per diameter.
        assert!(evaluations.stress <= 54 * 13, "{evaluations:?}");
        // Deterministic: a second run is bitwise identical.
        assert_eq!(search.run(bending_exact(w_star), |_| 0.0), outcome);
    }

    #[test]
    fn bisection_resolves_the_wall_to_a_hundredth_of_a_millimetre() {
        // With D ≤ 40 mm the optimum needs a wall thicker than e₀: the result lies within
        // the bisection resolution above the analytic wall and is feasible.
        let w_star = 3e-6;
        let search = DesignSearch { max_outer_diameter: 0.040, ..DesignSearch::default() };
        let outcome = search.run(bending_exact(w_star), |_| 0.0);
        let DesignOutcome::Feasible { section, stress_ratio, .. } = outcome else { panic!("{outcome:?}") };
        let d = section.outer_diameter;
        let e_star = analytic_wall(d, w_star).unwrap();
        assert!(e_star > E0);
        let e = section.wall_thickness;
        assert!(e >= e_star && e - e_star <= THICKNESS_RESOLUTION, "e {e} vs analytic {e_star}");
        assert!(stress_ratio <= 1.0 && stress_ratio > 0.99);
        // The chosen diameter is the lightest analytic one up to the resolution.
        for j in 0..search.grid_len() {
            let dj = search.grid_diameter(j);
            if let Some(ej) = analytic_wall(dj, w_star) {
                assert!(section.area() <= area(dj, ej) + PI * dj * THICKNESS_RESOLUTION, "D_j {dj}");
            }
        }
    }

    /// A callback that answers a feasibility query above the limit with a mere bound gives the
    /// outcome of the exact one, bit for bit.
    #[test]
    fn feasibility_bounds_give_the_exact_outcome() {
        for (w_star, max_d) in [(3e-6, MAX_OUTER_DIAMETER), (3e-6, 0.040), (1e-4, MAX_OUTER_DIAMETER)] {
            let search = DesignSearch { max_outer_diameter: max_d, ..DesignSearch::default() };
            let bounded = |s: &TubeSection, precision| match (precision, bending(w_star)(s)) {
                (StressPrecision::Feasibility, r) if r > MAX_STRESS_RATIO => MAX_STRESS_RATIO.next_up(),
                (_, r) => r,
            };
            assert_eq!(
                search.run(bounded, |_| 0.0),
                search.run(bending_exact(w_star), |_| 0.0),
                "W* {w_star}"
            );
        }
    }

    #[test]
    fn infeasible_everywhere_reports_the_best_solid_rod() {
        // Larger than W of the 79.667 mm solid rod (π·R³/4 ≈ 4.9e-5 m³).
        let w_star = 1e-4;
        let search = DesignSearch::default();
        let calls = Cell::new(0);
        let outcome = search.run(
            |s, precision| {
                calls.set(calls.get() + 1);
                assert_eq!(precision, StressPrecision::Exact, "only solid rods are evaluated");
                bending(w_star)(s)
            },
            |_| panic!("no collision check without a feasible section"),
        );
        let d = search.grid_diameter(53);
        let r_min = bending(w_star)(&TubeSection { outer_diameter: d, wall_thickness: 0.5 * d });
        assert_eq!(outcome, DesignOutcome::YieldStrength { r_min });
        assert!(r_min > 1.0);
        assert_eq!(calls.get(), 54, "one solid-rod evaluation per diameter");
    }

    #[test]
    fn self_collision_picks_the_lightest_free_section() {
        // Sections with D > 45 mm collide: the search must skip the lighter colliding
        // candidates and return the lightest one with D ≤ 45 mm.
        let w_star = 3e-6;
        let search = DesignSearch::default();
        let collide = |s: &TubeSection| if s.outer_diameter > 0.045 { 0.01 * s.outer_diameter } else { 0.0 };
        let outcome = search.run(bending_exact(w_star), collide);
        let DesignOutcome::Feasible { section, evaluations, .. } = outcome else { panic!("{outcome:?}") };
        assert!(section.outer_diameter <= 0.045);
        assert!(evaluations.collision > 1);
        let free = DesignSearch { max_outer_diameter: 0.045, ..search }.run(bending_exact(w_star), |_| 0.0);
        let DesignOutcome::Feasible { section: expected, .. } = free else { panic!("{free:?}") };
        assert_eq!(section, expected);

        // Everything collides: c of the lightest feasible section (the unconstrained optimum).
        let DesignOutcome::Feasible { section: lightest, .. } = search.run(bending_exact(w_star), |_| 0.0)
        else {
            panic!()
        };
        let all = search.run(bending_exact(w_star), |s| 0.01 * s.outer_diameter);
        assert_eq!(all, DesignOutcome::SelfCollision { c: 0.01 * lightest.outer_diameter });
    }

    #[test]
    fn nan_from_either_callback_is_a_design_error() {
        let search = DesignSearch::default();
        let w_star = 3e-6;
        let nan_at_50 =
            |s: &TubeSection, _| if s.outer_diameter > 0.05 { f64::NAN } else { bending(w_star)(s) };
        assert_eq!(search.run(nan_at_50, |_| 0.0), DesignOutcome::Error);
        assert_eq!(search.run(bending_exact(w_star), |_| f64::NAN), DesignOutcome::Error);
        // A feasible default wall needs no bisection: 2 calls per feasible diameter.
        let calls = Cell::new(0);
        let outcome = search.run(
            |_, _| {
                calls.set(calls.get() + 1);
                0.5
            },
            |_| 0.0,
        );
        assert_eq!(
            outcome,
            DesignOutcome::Feasible {
                section: TubeSection::DEFAULT,
                stress_ratio: 0.5,
                evaluations: DesignEvaluations { stress: 108, collision: 1 },
            }
        );
        assert_eq!(calls.get(), 108);
    }

    /// docs/model.md §7.3: the RNEA torques of a leg are affine in (λ, κ) — here even linear, as
    /// a leg without tube material is massless.
    #[test]
    fn leg_torques_are_affine_in_section_coefficients() {
        let dh = LegChain::Rrrs.mdh(&[0.2, 0.3, 0.25, 0.7, 1.1, 0.4, 0.05, 0.03, -0.04, 0.1]);
        let state = LegState {
            q: [0.3, -0.7, 1.1, 0.2, -0.4, 0.9],
            qd: [0.5, -1.2, 0.8, 2.0, -0.3, 0.6],
            qdd: [3.0, 1.5, -2.5, 4.0, 0.7, -1.1],
        };
        let gravity = Vector3::new(0.3, -0.4, -9.81);
        let tau =
            |tube: &TubeCoefficients| leg_inverse_dynamics(&dh, &leg_inertia(&dh, tube), &state, &gravity);
        let parts: SectionAffine<Vector6<f64>> = SectionAffine::from_fn(tau);
        assert_eq!(parts.fixed, Vector6::zeros());
        assert!(parts.per_mass.norm() > 1.0 && parts.per_radial.norm() > 1e-3);
        // λ and κ act differently (not parallel): the decomposition needs both terms.
        assert!(parts.per_mass.normalize().dot(&parts.per_radial.normalize()).abs() < 0.999);
        let density = InertialModel::default().density;
        for section in [
            TubeSection::DEFAULT,
            TubeSection { outer_diameter: 0.05, wall_thickness: 0.003 },
            TubeSection { outer_diameter: 0.08, wall_thickness: 0.04 },
        ] {
            let direct = tau(&section.coefficients(density));
            let combined = parts.at_section(&section, density);
            assert!((combined - direct).norm() <= 1e-13 * direct.norm(), "{section:?}");
        }
        // Arbitrary (λ, κ), far from physical sections.
        let tube = TubeCoefficients { mass_per_length: 3.7, radial_per_length: 0.42 };
        let direct = tau(&tube);
        assert!((parts.at(&tube) - direct).norm() <= 1e-13 * direct.norm());
    }

    /// The platform with a P → E tube is affine with the disc and payload as fixed part.
    #[test]
    fn platform_inertia_is_affine_in_section_coefficients() {
        let model = InertialModel::default();
        let t_p_e = Pose::new(rot_x(0.3), Vector3::new(0.0, 0.02, 0.1));
        let parts: SectionAffine<BodyInertia> =
            SectionAffine::from_fn(|tube| platform_inertia(0.05, &t_p_e, &model, tube));
        let disc = model.density * PI * 0.05 * 0.05 * model.platform_thickness;
        assert!((parts.fixed.mass - (disc + model.payload.mass)).abs() < 1e-14);
        assert!((parts.per_mass.mass - t_p_e.pos.norm()).abs() < 1e-14);
        let section = TubeSection { outer_diameter: 0.04, wall_thickness: 0.004 };
        let direct = platform_inertia(0.05, &t_p_e, &model, &section.coefficients(model.density));
        let combined = parts.at_section(&section, model.density);
        assert!((combined.mass - direct.mass).abs() < 1e-14);
        assert!((combined.h - direct.h).norm() < 1e-15);
        assert!((combined.i_o - direct.i_o).norm() < 1e-15);
    }
}
