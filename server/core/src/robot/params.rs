//! The normalized parameter vector `p` of one structure and task (docs/model.md §1.7).
//!
//! [`ParameterSettings`] holds what the task decides (reference length, task centre,
//! mounting, which groups are optimized and their limits); [`ParameterLayout`] turns a
//! structure plus these settings into the ordered parameter list that `prfit layout` prints
//! and maps a vector `p` to a [`RobotDescription`] without allocating.
//!
//! Order (absent groups skipped): `scale`; leg MDH parameters in `pkin` order without `d1`
//! and without α's fixed by the catalog; `base_x/y/z`; `ee_x/y/z`; `ee_rot_x/y/z`;
//! `base_tilt_x/y`, `base_rot_z`; `base_radius`; `platform_radius`; `base_pair_distance`,
//! `base_elevation`; `platform_pair_distance` or `platform_axis_angle`.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::Vector3;

use super::catalog::{CatalogEntry, FixedAlphas};
use super::chain::{DhKind, DhParam};
use super::coupling::CouplingParams;
use super::geometry::{GRAVITY_WORLD, Mounting, RobotDescription};
use super::structure::Structure;

/// Relative bound excursions up to this fraction of `ub − lb` are clamped, larger ones are
/// invalid input (docs/model.md §1.7).
pub const BOUND_TOLERANCE: f64 = 1e-9;

/// How one base-position coordinate is chosen (docs/model.md §1.7 group 2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BaseCoordinate {
    /// Not optimized: the coordinate sits at the task centre `x_T,mean`.
    Fixed,
    /// Optimized; with absolute limits `[lo, hi]` (m, world) the value is `p`, without them
    /// it is `x_T,mean + p·L_ref` with the default bounds (x, y `[−0.2, 0.2]`, z `[0, 1]`
    /// ceiling / `[−1, 0]` floor).
    Optimized(Option<[f64; 2]>),
}

/// Limits of a coupling radius (docs/model.md §1.7 groups 6, 7).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RadiusLimits {
    /// Absolute limits `[lo, hi]` (m); `r = p`.
    Absolute([f64; 2]),
    /// Relative: `r_b = scale·p`, `p ∈ [0.1, 5]`; `r_p = r_b·p`, `p ∈ [0.1, 2]`.
    Relative,
}

/// End-effector position or rotation: fixed by the task or optimized (docs/model.md §1.7 groups 3, 4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EeSetting {
    /// Fixed value: `r_P_E` (m) or `φ_PE` (rad, XYZ Euler).
    Fixed(Vector3<f64>),
    /// Optimized: `r_P_E = scale·p`, `p ∈ [−1, 1]`; `φ_PE = p`, `p ∈ [0, π]`.
    Optimized,
}

/// What the task decides about the parameter vector (docs/model.md §1.7).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParameterSettings {
    /// Reference length `L_ref` (m).
    pub reference_length: f64,
    /// Task box centre `x_T,mean` (m, world).
    pub task_center: Vector3<f64>,
    /// Floor or ceiling mounting.
    pub mounting: Mounting,
    /// Absolute scale bounds (m); `None` = `[1e-3, 3]·L_ref`.
    pub scale_limits: Option<[f64; 2]>,
    /// Base position per world coordinate x, y, z.
    pub base_position: [BaseCoordinate; 3],
    /// Base rotation about its (mounted) z axis optimized (`base_rot_z`).
    pub base_rotation_z: bool,
    /// Base tilt about x and y optimized (`base_tilt_x`, `base_tilt_y`).
    pub base_tilt: bool,
    /// Base radius limits.
    pub base_radius: RadiusLimits,
    /// Platform radius limits.
    pub platform_radius: RadiusLimits,
    /// End-effector position `r_P_E`.
    pub ee_position: EeSetting,
    /// End-effector rotation `φ_PE`.
    pub ee_rotation: EeSetting,
}

impl ParameterSettings {
    /// The HRC decision of docs/model.md §1.7: `L_ref = 2.075` m, task centre `(0, 0, 1.025)`,
    /// ceiling, base z absolute `[2.1, 3.1]` m, base z rotation, base radius `[0.10, 1.00]` m,
    /// platform radius `[0.05, 0.30]` m, base x/y, tilt, EE position and rotation fixed at 0.
    pub fn hrc() -> Self {
        Self {
            reference_length: 2.075,
            task_center: Vector3::new(0.0, 0.0, 1.025),
            mounting: Mounting::Ceiling,
            scale_limits: None,
            base_position: [
                BaseCoordinate::Fixed,
                BaseCoordinate::Fixed,
                BaseCoordinate::Optimized(Some([2.1, 3.1])),
            ],
            base_rotation_z: true,
            base_tilt: false,
            base_radius: RadiusLimits::Absolute([0.10, 1.00]),
            platform_radius: RadiusLimits::Absolute([0.05, 0.30]),
            ee_position: EeSetting::Fixed(Vector3::zeros()),
            ee_rotation: EeSetting::Fixed(Vector3::zeros()),
        }
    }

    /// Sets `x_T,mean` and `L_ref = max(D_task, D_base)` from the bounding box of all task
    /// positions (m, world) and the current base-position settings (docs/model.md §1.7):
    /// `D_task` = box diagonal, `D_base` = largest distance from the box centre to a corner
    /// of the absolute base-position box (fixed coordinates at the centre; coordinates
    /// without absolute limits do not contribute), 0 without absolute limits; 1 if both are 0.
    pub fn with_task_box(mut self, min: Vector3<f64>, max: Vector3<f64>) -> Self {
        let center = (min + max) / 2.0;
        let d_task = (max - min).norm();
        let far: Vector3<f64> = Vector3::from_fn(|k, _| match self.base_position[k] {
            BaseCoordinate::Optimized(Some([lo, hi])) => (lo - center[k]).abs().max((hi - center[k]).abs()),
            _ => 0.0,
        });
        let l_ref = d_task.max(far.norm());
        self.task_center = center;
        self.reference_length = if l_ref > 0.0 { l_ref } else { 1.0 };
        self
    }

    /// Scale bounds `[lo, hi]` (m).
    pub fn scale_bounds(&self) -> [f64; 2] {
        self.scale_limits.unwrap_or([1e-3 * self.reference_length, 3.0 * self.reference_length])
    }

    fn validate(&self) -> Result<(), LayoutError> {
        let bad = |setting: &'static str, reason: String| Err(LayoutError { setting, reason });
        let interval = |setting: &'static str, [lo, hi]: [f64; 2], positive: bool| {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return bad(setting, format!("limits [{lo}, {hi}] must be finite with lower < upper"));
            }
            if positive && lo <= 0.0 {
                return bad(setting, format!("lower limit {lo} must be > 0"));
            }
            Ok(())
        };
        let l = self.reference_length;
        if !(l.is_finite() && l > 0.0) {
            return bad("reference_length", format!("L_ref = {l} must be finite and > 0"));
        }
        if !self.task_center.iter().all(|v| v.is_finite()) {
            return bad("task_center", format!("{:?} must be finite", self.task_center));
        }
        interval("scale", self.scale_bounds(), true)?;
        for (k, c) in self.base_position.iter().enumerate() {
            if let BaseCoordinate::Optimized(Some(lim)) = c {
                interval(["base_x", "base_y", "base_z"][k], *lim, false)?;
            }
        }
        if let RadiusLimits::Absolute(lim) = self.base_radius {
            interval("base_radius", lim, true)?;
        }
        if let RadiusLimits::Absolute(lim) = self.platform_radius {
            interval("platform_radius", lim, true)?;
        }
        for (setting, ee) in [("ee_position", self.ee_position), ("ee_rotation", self.ee_rotation)] {
            if let EeSetting::Fixed(v) = ee
                && !v.iter().all(|x| x.is_finite())
            {
                return bad(setting, format!("fixed value {v:?} must be finite"));
            }
        }
        Ok(())
    }
}

/// Invalid [`ParameterSettings`] or structure data.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("parameter setting `{setting}`: {reason}")]
pub struct LayoutError {
    /// The setting at fault.
    pub setting: &'static str,
    /// What is wrong.
    pub reason: String,
}

/// An invalid normalized vector (`invalid_input`, docs/model.md §1.7, §5.1).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// The vector has the wrong number of entries.
    #[error("parameter vector has {got} entries, the layout needs {expected}")]
    WrongLength {
        /// Layout length.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// NaN or infinite entry.
    #[error("parameter {index} `{name}` is not finite ({value})")]
    NonFinite {
        /// 0-based index.
        index: usize,
        /// Parameter name.
        name: &'static str,
        /// The value.
        value: f64,
    },
    /// Entry outside its bounds by more than `1e-9·(ub − lb)`.
    #[error("parameter {index} `{name}` = {value} is outside its bounds [{lower}, {upper}]")]
    OutOfBounds {
        /// 0-based index.
        index: usize,
        /// Parameter name.
        name: &'static str,
        /// The value.
        value: f64,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
}

/// One entry of the layout, as `prfit layout` prints it (docs/interfaces.md §3).
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterInfo {
    /// Name, e.g. `scale`, `leg_a2`, `base_z` (docs/model.md §1.7).
    pub name: &'static str,
    /// Lower bound of the normalized value.
    pub lower: f64,
    /// Upper bound of the normalized value.
    pub upper: f64,
    /// Unit of the normalized value: `m`, `rad` or `1` (relative).
    pub unit: &'static str,
    /// The physical mapping in words.
    pub meaning: String,
}

/// Unit of the physical value a parameter sets (docs/model.md §1.7, column "physical value").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhysicalUnit {
    /// A length or position (m).
    Metre,
    /// An angle (rad).
    Radian,
}

impl PhysicalUnit {
    /// `m` or `rad`.
    pub fn symbol(self) -> &'static str {
        match self {
            PhysicalUnit::Metre => "m",
            PhysicalUnit::Radian => "rad",
        }
    }
}

/// What a parameter sets.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Slot {
    Scale,
    /// Index into `pkin`; lengths scale with `s`.
    Leg(usize, DhKind),
    /// World coordinate k; absolute (`r = p`) or relative to the task centre.
    BasePosition(usize, bool),
    EePosition(usize),
    EeRotation(usize),
    /// Euler angle k of `φ_b` (0, 1 tilt; 2 z rotation).
    BaseRotation(usize),
    /// Absolute or relative to the scale.
    BaseRadius(bool),
    /// Absolute or relative to the base radius.
    PlatformRadius(bool),
    BasePairDistance,
    BaseElevation,
    PlatformPairDistance,
    PlatformAxisAngle,
}

/// Longest `pkin` of any chain (6-RRRS: 10 entries including `d1`).
const MAX_PKIN: usize = 10;

/// `leg_<name>` of an MDH parameter.
fn leg_name(p: DhParam) -> &'static str {
    const A: [&str; 6] = ["leg_a1", "leg_a2", "leg_a3", "leg_a4", "leg_a5", "leg_a6"];
    const ALPHA: [&str; 6] =
        ["leg_alpha1", "leg_alpha2", "leg_alpha3", "leg_alpha4", "leg_alpha5", "leg_alpha6"];
    const D: [&str; 6] = ["leg_d1", "leg_d2", "leg_d3", "leg_d4", "leg_d5", "leg_d6"];
    let table = match p.kind {
        DhKind::A => &A,
        DhKind::Alpha => &ALPHA,
        DhKind::D => &D,
    };
    table[(p.joint.clamp(1, 6)) - 1]
}

/// The ordered normalized parameters of one structure and task, and their physical mapping
/// (docs/model.md §1.7).
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterLayout {
    structure: Structure,
    settings: ParameterSettings,
    /// `pkin` values that are not optimized (`d1 = 0`, catalog-fixed α's).
    fixed_pkin: [f64; MAX_PKIN],
    params: Vec<ParameterInfo>,
    slots: Vec<Slot>,
}

impl ParameterLayout {
    /// Builds the layout of `structure` (mirror included) whose catalog row fixes
    /// `fixed_alphas`, under `settings` (docs/model.md §1.7).
    pub fn new(
        structure: Structure,
        fixed_alphas: &FixedAlphas,
        settings: &ParameterSettings,
    ) -> Result<Self, LayoutError> {
        settings.validate()?;
        let chain = structure.chain;
        let pkin = chain.pkin();
        for (joint, _) in fixed_alphas.iter() {
            if !pkin.iter().any(|p| p.kind == DhKind::Alpha && p.joint == joint) {
                return Err(LayoutError {
                    setting: "fixed_alphas",
                    reason: format!("alpha{joint} is not a free parameter of 6-{chain}"),
                });
            }
        }
        let mut layout = Self {
            structure,
            settings: *settings,
            fixed_pkin: [0.0; MAX_PKIN],
            params: Vec::new(),
            slots: Vec::new(),
        };
        let mut push = |slot: Slot, name: &'static str, [lower, upper]: [f64; 2], unit, meaning: String| {
            layout.slots.push(slot);
            layout.params.push(ParameterInfo { name, lower, upper, unit, meaning });
        };
        let [s_lo, s_hi] = settings.scale_bounds();
        push(Slot::Scale, "scale", [s_lo, s_hi], "m", "scale s = p (m)".into());

        let mut fixed_pkin = [0.0; MAX_PKIN];
        for (i, p) in pkin.iter().enumerate() {
            let dh = p.name();
            match p.kind {
                DhKind::D if p.joint == 1 => fixed_pkin[i] = 0.0,
                DhKind::Alpha => match fixed_alphas.get(p.joint) {
                    Some(v) => fixed_pkin[i] = v,
                    None => push(
                        Slot::Leg(i, p.kind),
                        leg_name(*p),
                        [0.0, FRAC_PI_2],
                        "rad",
                        format!("{dh} = p (rad)"),
                    ),
                },
                DhKind::A => {
                    push(Slot::Leg(i, p.kind), leg_name(*p), [-1.0, 1.0], "1", format!("{dh} = s·p (m)"))
                }
                DhKind::D => {
                    let mirror = if structure.mirror { "; legs 2, 4, 6 negated" } else { "" };
                    push(
                        Slot::Leg(i, p.kind),
                        leg_name(*p),
                        [-1.0, 1.0],
                        "1",
                        format!("{dh} = s·p (m{mirror})"),
                    )
                }
            }
        }

        const AXES: [&str; 3] = ["x", "y", "z"];
        for (k, c) in settings.base_position.iter().enumerate() {
            let name = ["base_x", "base_y", "base_z"][k];
            match *c {
                BaseCoordinate::Fixed => {}
                BaseCoordinate::Optimized(Some(lim)) => push(
                    Slot::BasePosition(k, true),
                    name,
                    lim,
                    "m",
                    format!("base origin {} = p (m, world)", AXES[k]),
                ),
                BaseCoordinate::Optimized(None) => {
                    let lim = match (k, settings.mounting) {
                        (0 | 1, _) => [-0.2, 0.2],
                        (_, Mounting::Ceiling) => [0.0, 1.0],
                        (_, Mounting::Floor) => [-1.0, 0.0],
                    };
                    push(
                        Slot::BasePosition(k, false),
                        name,
                        lim,
                        "1",
                        format!("base origin {0} = x_T,mean,{0} + L_ref·p (m, world)", AXES[k]),
                    )
                }
            }
        }
        if settings.ee_position == EeSetting::Optimized {
            for (k, name) in ["ee_x", "ee_y", "ee_z"].into_iter().enumerate() {
                let meaning = format!("r_P_E,{} = s·p (m)", AXES[k]);
                push(Slot::EePosition(k), name, [-1.0, 1.0], "1", meaning);
            }
        }
        if settings.ee_rotation == EeSetting::Optimized {
            for (k, name) in ["ee_rot_x", "ee_rot_y", "ee_rot_z"].into_iter().enumerate() {
                let meaning = format!("φ_PE,{} = p (rad, XYZ Euler)", AXES[k]);
                push(Slot::EeRotation(k), name, [0.0, PI], "rad", meaning);
            }
        }
        if settings.base_tilt {
            for (k, name) in ["base_tilt_x", "base_tilt_y"].into_iter().enumerate() {
                let meaning = format!("base tilt φ_b,{} = p (rad)", AXES[k]);
                push(Slot::BaseRotation(k), name, [-PI, PI], "rad", meaning);
            }
        }
        if settings.base_rotation_z {
            push(
                Slot::BaseRotation(2),
                "base_rot_z",
                [-PI, PI],
                "rad",
                "base rotation φ_b,z = p (rad)".into(),
            );
        }
        match settings.base_radius {
            RadiusLimits::Absolute(lim) => {
                push(Slot::BaseRadius(true), "base_radius", lim, "m", "r_b = p (m)".into())
            }
            RadiusLimits::Relative => {
                push(Slot::BaseRadius(false), "base_radius", [0.1, 5.0], "1", "r_b = s·p (m)".into())
            }
        }
        match settings.platform_radius {
            RadiusLimits::Absolute(lim) => {
                push(Slot::PlatformRadius(true), "platform_radius", lim, "m", "r_p = p (m)".into())
            }
            RadiusLimits::Relative => push(
                Slot::PlatformRadius(false),
                "platform_radius",
                [0.1, 2.0],
                "1",
                "r_p = r_b·p (m)".into(),
            ),
        }
        let pair = [0.2, 2.0 * 3f64.sqrt()];
        let base = structure.base;
        if base.is_pairwise() {
            push(Slot::BasePairDistance, "base_pair_distance", pair, "1", "d_b = r_b·p (m)".into());
        }
        if base.has_elevation() {
            push(Slot::BaseElevation, "base_elevation", [0.0, PI], "rad", "γ = p (rad)".into());
        }
        let platform = structure.platform;
        if platform.is_pairwise() {
            push(Slot::PlatformPairDistance, "platform_pair_distance", pair, "1", "d_p = r_p·p (m)".into());
        } else if platform.number() == 8 {
            push(Slot::PlatformAxisAngle, "platform_axis_angle", [-PI, PI], "rad", "ψ = p (rad)".into());
        }
        layout.fixed_pkin = fixed_pkin;
        Ok(layout)
    }

    /// The layout of a catalog row (no mirror) with its fixed α's.
    pub fn for_entry(entry: &CatalogEntry, settings: &ParameterSettings) -> Result<Self, LayoutError> {
        Self::new(entry.structure, &entry.fixed_alphas, settings)
    }

    /// The structure the layout describes.
    pub fn structure(&self) -> Structure {
        self.structure
    }

    /// The settings it was built with.
    pub fn settings(&self) -> &ParameterSettings {
        &self.settings
    }

    /// The parameters in vector order.
    pub fn parameters(&self) -> &[ParameterInfo] {
        &self.params
    }

    /// Number of parameters `n`.
    pub fn len(&self) -> usize {
        self.params.len()
    }

    /// Never `true`: `scale` is always present.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// Index of the parameter called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.name == name)
    }

    /// Checks entry `index` and clamps excursions up to `1e-9·(ub − lb)` (docs/model.md §1.7).
    #[inline]
    fn checked(&self, index: usize, value: f64) -> Result<f64, ParamError> {
        let info = &self.params[index];
        if !value.is_finite() {
            return Err(ParamError::NonFinite { index, name: info.name, value });
        }
        let tol = BOUND_TOLERANCE * (info.upper - info.lower);
        if value < info.lower - tol || value > info.upper + tol {
            return Err(ParamError::OutOfBounds {
                index,
                name: info.name,
                value,
                lower: info.lower,
                upper: info.upper,
            });
        }
        Ok(value.clamp(info.lower, info.upper))
    }

    /// Validates `p` without mapping it.
    pub fn validate(&self, p: &[f64]) -> Result<(), ParamError> {
        if p.len() != self.len() {
            return Err(ParamError::WrongLength { expected: self.len(), got: p.len() });
        }
        (0..p.len()).try_for_each(|i| self.checked(i, p[i]).map(|_| ()))
    }

    /// Maps a normalized vector to the physical robot (docs/model.md §1.7); no heap allocation.
    ///
    /// `a = s·p`, `d = s·p`, `α = p` (`d1 = 0`, catalog-fixed α's inserted); base position `p`
    /// or `x_T,mean + p·L_ref` (fixed coordinates at `x_T,mean`); `r_P_E = s·p`, `φ_PE = p`;
    /// `φ_b = p`; `r_b = p` or `s·p`; `r_p = p` or `r_b·p`; `d_b = p·r_b`, `γ = p`,
    /// `d_p = p·r_p`, `ψ = p`. Gravity [`GRAVITY_WORLD`].
    pub fn to_robot(&self, p: &[f64]) -> Result<RobotDescription, ParamError> {
        if p.len() != self.len() {
            return Err(ParamError::WrongLength { expected: self.len(), got: p.len() });
        }
        let st = &self.settings;
        let n_pkin = self.structure.chain.pkin().len();
        let mut pkin = self.fixed_pkin;
        let mut scale = 0.0;
        let mut base_position = st.task_center;
        let mut base_rotation = Vector3::zeros();
        let mut ee_position = match st.ee_position {
            EeSetting::Fixed(v) => v,
            EeSetting::Optimized => Vector3::zeros(),
        };
        let mut ee_rotation = match st.ee_rotation {
            EeSetting::Fixed(v) => v,
            EeSetting::Optimized => Vector3::zeros(),
        };
        let mut base = CouplingParams::default();
        let mut platform = CouplingParams::default();
        // The layout order puts every dependency (scale, r_b, r_p) before its users.
        for (i, slot) in self.slots.iter().enumerate() {
            let v = self.checked(i, p[i])?;
            match *slot {
                Slot::Scale => scale = v,
                Slot::Leg(k, DhKind::Alpha) => pkin[k] = v,
                Slot::Leg(k, _) => pkin[k] = scale * v,
                Slot::BasePosition(k, true) => base_position[k] = v,
                Slot::BasePosition(k, false) => {
                    base_position[k] = st.task_center[k] + v * st.reference_length
                }
                Slot::EePosition(k) => ee_position[k] = scale * v,
                Slot::EeRotation(k) => ee_rotation[k] = v,
                Slot::BaseRotation(k) => base_rotation[k] = v,
                Slot::BaseRadius(absolute) => base.radius = if absolute { v } else { scale * v },
                Slot::PlatformRadius(absolute) => {
                    platform.radius = if absolute { v } else { base.radius * v }
                }
                Slot::BasePairDistance => base.pair_distance = v * base.radius,
                Slot::BaseElevation => base.angle = v,
                Slot::PlatformPairDistance => platform.pair_distance = v * platform.radius,
                Slot::PlatformAxisAngle => platform.angle = v,
            }
        }
        Ok(RobotDescription {
            structure: self.structure,
            leg: self.structure.chain.mdh(&pkin[..n_pkin]),
            base,
            platform,
            mounting: st.mounting,
            base_position,
            base_rotation,
            ee_position,
            ee_rotation,
            gravity: GRAVITY_WORLD,
        })
    }

    /// Unit of the physical value of every parameter, in vector order ([`ParameterLayout::physical`]).
    pub fn physical_units(&self) -> Vec<PhysicalUnit> {
        self.slots
            .iter()
            .map(|slot| match slot {
                Slot::Leg(_, DhKind::Alpha)
                | Slot::EeRotation(_)
                | Slot::BaseRotation(_)
                | Slot::BaseElevation
                | Slot::PlatformAxisAngle => PhysicalUnit::Radian,
                _ => PhysicalUnit::Metre,
            })
            .collect()
    }

    /// The physical value of every parameter of `p`, in vector order and SI units
    /// ([`ParameterLayout::physical_units`]; docs/model.md §1.7, column "physical value"), read
    /// from [`ParameterLayout::to_robot`]: the scale `s` (m); the MDH parameter (a, d in m — the
    /// value of legs 1, 3, 5 of a mirrored structure —, α in rad); the base origin coordinate in
    /// the world (m); `r_P_E` (m), `φ_PE` and `φ_b` (rad); `r_b`, `r_p`, `d_b`, `d_p` (m); γ and ψ
    /// (rad). Allocates; not for per-particle use.
    pub fn physical(&self, p: &[f64]) -> Result<Vec<f64>, ParamError> {
        let desc = self.to_robot(p)?;
        let pkin = self.structure.chain.pkin();
        let mut values = Vec::with_capacity(self.slots.len());
        for (i, slot) in self.slots.iter().enumerate() {
            values.push(match *slot {
                Slot::Scale => self.checked(i, p[i])?,
                Slot::Leg(k, kind) => {
                    let j = pkin[k].joint - 1;
                    match kind {
                        DhKind::A => desc.leg.a[j],
                        DhKind::Alpha => desc.leg.alpha[j],
                        DhKind::D => desc.leg.d[j],
                    }
                }
                Slot::BasePosition(k, _) => desc.base_position[k],
                Slot::EePosition(k) => desc.ee_position[k],
                Slot::EeRotation(k) => desc.ee_rotation[k],
                Slot::BaseRotation(k) => desc.base_rotation[k],
                Slot::BaseRadius(_) => desc.base.radius,
                Slot::PlatformRadius(_) => desc.platform.radius,
                Slot::BasePairDistance => desc.base.pair_distance,
                Slot::BaseElevation => desc.base.angle,
                Slot::PlatformPairDistance => desc.platform.pair_distance,
                Slot::PlatformAxisAngle => desc.platform.angle,
            });
        }
        Ok(values)
    }

    /// The normalized vector of a physical robot of this structure at the given `scale` (m;
    /// the scale is redundant with the relative lengths, so the caller chooses it): the
    /// inverse of [`ParameterLayout::to_robot`] for everything the layout optimizes. Values
    /// are neither checked nor clamped; non-optimized quantities are ignored. Not for
    /// per-particle use.
    pub fn normalize(&self, desc: &RobotDescription, scale: f64) -> Vec<f64> {
        let st = &self.settings;
        let pkin: Vec<f64> = self
            .structure
            .chain
            .pkin()
            .iter()
            .map(|q| {
                let j = q.joint - 1;
                match q.kind {
                    DhKind::A => desc.leg.a[j],
                    DhKind::Alpha => desc.leg.alpha[j],
                    DhKind::D => desc.leg.d[j],
                }
            })
            .collect();
        let ratio = |num: f64, den: f64| if den != 0.0 { num / den } else { 0.0 };
        self.slots
            .iter()
            .map(|slot| match *slot {
                Slot::Scale => scale,
                Slot::Leg(k, DhKind::Alpha) => pkin[k],
                Slot::Leg(k, _) => ratio(pkin[k], scale),
                Slot::BasePosition(k, true) => desc.base_position[k],
                Slot::BasePosition(k, false) => {
                    ratio(desc.base_position[k] - st.task_center[k], st.reference_length)
                }
                Slot::EePosition(k) => ratio(desc.ee_position[k], scale),
                Slot::EeRotation(k) => desc.ee_rotation[k],
                Slot::BaseRotation(k) => desc.base_rotation[k],
                Slot::BaseRadius(absolute) => {
                    if absolute {
                        desc.base.radius
                    } else {
                        ratio(desc.base.radius, scale)
                    }
                }
                Slot::PlatformRadius(absolute) => {
                    if absolute {
                        desc.platform.radius
                    } else {
                        ratio(desc.platform.radius, desc.base.radius)
                    }
                }
                Slot::BasePairDistance => ratio(desc.base.pair_distance, desc.base.radius),
                Slot::BaseElevation => desc.base.angle,
                Slot::PlatformPairDistance => ratio(desc.platform.pair_distance, desc.platform.radius),
                Slot::PlatformAxisAngle => desc.platform.angle,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::valid::HRC_6_RUS_G6P4_PARAMETERS;
    use crate::robot::catalog::Catalog;
    use crate::robot::chain::LegChain;
    use crate::robot::geometry::Robot;
    use nalgebra::Matrix3;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_4;

    fn layout(name: &str, settings: &ParameterSettings) -> ParameterLayout {
        let cat = Catalog::builtin();
        let (entry, structure) = cat.resolve_structure(name).unwrap();
        ParameterLayout::new(structure, &entry.fixed_alphas, settings).unwrap()
    }

    fn names(l: &ParameterLayout) -> Vec<&'static str> {
        l.parameters().iter().map(|p| p.name).collect()
    }

    fn lower(l: &ParameterLayout) -> Vec<f64> {
        l.parameters().iter().map(|p| p.lower).collect()
    }

    fn upper(l: &ParameterLayout) -> Vec<f64> {
        l.parameters().iter().map(|p| p.upper).collect()
    }

    /// Every setting switched on, relative limits, floor mounting.
    fn everything() -> ParameterSettings {
        ParameterSettings {
            reference_length: 1.5,
            task_center: Vector3::new(0.1, -0.2, 0.7),
            mounting: Mounting::Floor,
            scale_limits: None,
            base_position: [BaseCoordinate::Optimized(None); 3],
            base_rotation_z: true,
            base_tilt: true,
            base_radius: RadiusLimits::Relative,
            platform_radius: RadiusLimits::Relative,
            ee_position: EeSetting::Optimized,
            ee_rotation: EeSetting::Optimized,
        }
    }

    #[test]
    fn hrc_counts_follow_the_table() {
        let cat = Catalog::builtin();
        let hrc = ParameterSettings::hrc();
        for chain in LegChain::ALL {
            let (lo, hi) = match chain {
                LegChain::Rus => (11, 14),
                LegChain::Rrrs => (14, 17),
                LegChain::Ruru | LegChain::Ruur => (12, 15),
                LegChain::Rruu => (13, 16),
            };
            let mut seen = [false; 4];
            for entry in cat.admitted(chain) {
                let l = ParameterLayout::for_entry(entry, &hrc).unwrap();
                let s = entry.structure;
                let n_g = match s.base.number() {
                    4..=7 => 1,
                    8 => 2,
                    _ => 0,
                };
                let n_p = usize::from(s.platform.is_pairwise() || s.platform.number() == 8);
                assert_eq!(l.len(), 5 + chain.n_dh() + n_g + n_p, "{entry}");
                assert!((lo..=hi).contains(&l.len()), "{entry}");
                seen[n_g + n_p] = true;
            }
            // RRRS has no G4 and only P1/P4, still every column is reached.
            assert_eq!(seen, [true; 4], "{chain}");
        }
        assert_eq!(layout("6-RUS:G1P1", &hrc).len(), 11);
        assert_eq!(layout("6-RUS:G4P1", &hrc).len(), 12);
        assert_eq!(layout("6-RRRS:G8P4", &hrc).len(), 17);
        assert_eq!(layout("6-RRUU:G8P8", &hrc).len(), 16);
        assert_eq!(layout("6-RUUR:G9P3", &hrc).len(), 12);
    }

    #[test]
    fn hrc_example_names_and_bounds() {
        let l = layout("6-RUS:G6P4", &ParameterSettings::hrc());
        assert_eq!(names(&l), HRC_6_RUS_G6P4_PARAMETERS);
        let r3 = 2.0 * 3f64.sqrt();
        let close =
            |a: Vec<f64>, b: [f64; 13]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 1e-15 * y.abs());
        assert!(close(
            lower(&l),
            [0.002075, -1.0, -1.0, 0.0, 0.0, -1.0, -1.0, 2.1, -PI, 0.10, 0.05, 0.2, 0.2]
        ));
        assert!(close(
            upper(&l),
            [6.225, 1.0, 1.0, FRAC_PI_2, FRAC_PI_2, 1.0, 1.0, 3.1, PI, 1.00, 0.30, r3, r3]
        ));
        assert_eq!(l.parameters()[7].unit, "m");
        assert_eq!(l.index_of("base_rot_z"), Some(8));
    }

    #[test]
    fn full_order_with_every_group() {
        let l = layout("6-RRUU:G8P8", &everything());
        assert_eq!(
            names(&l),
            [
                "scale",
                "leg_a2",
                "leg_a3",
                "leg_a5",
                "leg_alpha2",
                "leg_alpha3",
                "leg_d2",
                "leg_d3",
                "leg_d5",
                "base_x",
                "base_y",
                "base_z",
                "ee_x",
                "ee_y",
                "ee_z",
                "ee_rot_x",
                "ee_rot_y",
                "ee_rot_z",
                "base_tilt_x",
                "base_tilt_y",
                "base_rot_z",
                "base_radius",
                "platform_radius",
                "base_pair_distance",
                "base_elevation",
                "platform_axis_angle"
            ]
        );
        let i = l.index_of("base_x").unwrap();
        assert_eq!(lower(&l)[i..i + 3], [-0.2, -0.2, -1.0]);
        assert_eq!(upper(&l)[i..i + 3], [0.2, 0.2, 0.0]);
        let ceiling = ParameterSettings { mounting: Mounting::Ceiling, ..everything() };
        assert_eq!(lower(&layout("6-RRUU:G8P8", &ceiling))[i + 2], 0.0);
        assert_eq!(upper(&layout("6-RRUU:G8P8", &ceiling))[i + 2], 1.0);
    }

    #[test]
    fn physical_mapping() {
        let st = everything();
        let l = layout("6-RUS:G8P4", &st);
        let p: Vec<f64> = l.parameters().iter().map(|q| q.lower + 0.3 * (q.upper - q.lower)).collect();
        let get = |name: &str| p[l.index_of(name).unwrap()];
        let d = l.to_robot(&p).unwrap();
        let s = get("scale");
        assert_eq!(d.leg.a[1], s * get("leg_a2"));
        assert_eq!(d.leg.a[3], s * get("leg_a4"));
        assert_eq!(d.leg.alpha[1], get("leg_alpha2"));
        assert_eq!(d.leg.alpha[3], get("leg_alpha4"));
        assert_eq!(d.leg.d, [0.0, s * get("leg_d2"), 0.0, s * get("leg_d4"), 0.0, 0.0]);
        assert_eq!(d.leg.alpha[2], FRAC_PI_2);
        for (k, n) in ["base_x", "base_y", "base_z"].into_iter().enumerate() {
            assert!((d.base_position[k] - (st.task_center[k] + get(n) * st.reference_length)).abs() < 1e-15);
        }
        assert_eq!(d.ee_position, Vector3::new(get("ee_x"), get("ee_y"), get("ee_z")) * s);
        assert_eq!(d.ee_rotation, Vector3::new(get("ee_rot_x"), get("ee_rot_y"), get("ee_rot_z")));
        assert_eq!(d.base_rotation, Vector3::new(get("base_tilt_x"), get("base_tilt_y"), get("base_rot_z")));
        assert_eq!(d.base.radius, s * get("base_radius"));
        assert_eq!(d.platform.radius, d.base.radius * get("platform_radius"));
        assert_eq!(d.base.pair_distance, get("base_pair_distance") * d.base.radius);
        assert_eq!(d.base.angle, get("base_elevation"));
        assert_eq!(d.platform.pair_distance, get("platform_pair_distance") * d.platform.radius);
        assert_eq!((d.mounting, d.gravity), (Mounting::Floor, GRAVITY_WORLD));

        // HRC: absolute base z and radii, fixed x/y at the task centre, fixed EE.
        let hrc = ParameterSettings::hrc();
        let l = layout("6-RUUR:G6P8:mirror", &hrc);
        let p: Vec<f64> = l.parameters().iter().map(|q| q.lower + 0.6 * (q.upper - q.lower)).collect();
        let d = l.to_robot(&p).unwrap();
        let get = |name: &str| p[l.index_of(name).unwrap()];
        assert!(d.structure.mirror);
        assert_eq!(d.base_position, Vector3::new(0.0, 0.0, get("base_z")));
        assert_eq!((d.base.radius, d.platform.radius), (get("base_radius"), get("platform_radius")));
        assert_eq!(d.platform.angle, get("platform_axis_angle"));
        assert_eq!((d.ee_position, d.ee_rotation), (Vector3::zeros(), Vector3::zeros()));
        assert_eq!(d.base_rotation, Vector3::new(0.0, 0.0, get("base_rot_z")));
        assert_eq!(d.mounting, Mounting::Ceiling);
        assert!(l.parameters().iter().find(|q| q.name == "leg_d2").unwrap().meaning.contains("negated"));

        // Inverse mapping round trip.
        let q = l.normalize(&d, get("scale"));
        for (a, b) in q.iter().zip(&p) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }

    #[test]
    fn physical_values_follow_the_mapping() {
        // Relative settings: every physical value differs from its normalized one.
        let l = layout("6-RUUR:G8P8", &everything());
        let p: Vec<f64> = l.parameters().iter().map(|q| q.lower + 0.3 * (q.upper - q.lower)).collect();
        let d = l.to_robot(&p).unwrap();
        let (values, units) = (l.physical(&p).unwrap(), l.physical_units());
        assert_eq!((values.len(), units.len()), (l.len(), l.len()));
        let get = |name: &str| {
            let i = l.index_of(name).unwrap();
            (values[i], units[i])
        };
        let (m, rad) = (PhysicalUnit::Metre, PhysicalUnit::Radian);
        assert_eq!(get("scale"), (p[0], m));
        assert_eq!(get("leg_a2"), (d.leg.a[1], m));
        assert_eq!(get("leg_alpha2"), (d.leg.alpha[1], rad));
        assert_eq!(get("leg_d2"), (d.leg.d[1], m));
        assert_eq!(get("base_z"), (d.base_position.z, m));
        assert_eq!(get("ee_y"), (d.ee_position.y, m));
        assert_eq!(get("ee_rot_z"), (d.ee_rotation.z, rad));
        assert_eq!(get("base_tilt_x"), (d.base_rotation.x, rad));
        assert_eq!(get("base_rot_z"), (d.base_rotation.z, rad));
        assert_eq!(get("base_radius"), (d.base.radius, m));
        assert_eq!(get("platform_radius"), (d.platform.radius, m));
        assert_eq!(get("base_pair_distance"), (d.base.pair_distance, m));
        assert_eq!(get("base_elevation"), (d.base.angle, rad));
        assert_eq!(get("platform_axis_angle"), (d.platform.angle, rad));
        assert_ne!(get("leg_a2").0, p[l.index_of("leg_a2").unwrap()]);
        assert_eq!((m.symbol(), rad.symbol()), ("m", "rad"));
        // P4's pair distance is a length; invalid vectors are refused as by `to_robot`.
        let l = layout("6-RUS:G6P4", &ParameterSettings::hrc());
        let p = crate::fixtures::valid::VALID_6_RUS_G6P4;
        let i = l.index_of("platform_pair_distance").unwrap();
        let values = l.physical(&p).unwrap();
        assert_eq!(values[i], l.to_robot(&p).unwrap().platform.pair_distance);
        assert_eq!(l.physical_units()[i], PhysicalUnit::Metre);
        assert_eq!(l.physical(&p[..5]), Err(ParamError::WrongLength { expected: 13, got: 5 }));
    }

    #[test]
    fn fixed_alphas_are_skipped() {
        let s: Structure = "6-RRRS:G1P1".parse().unwrap();
        let fixed = FixedAlphas::NONE.with(2, 0.0).with(4, FRAC_PI_2);
        let l = ParameterLayout::new(s, &fixed, &ParameterSettings::hrc()).unwrap();
        assert_eq!(l.len(), 14 - 2);
        let n = names(&l);
        assert!(!n.contains(&"leg_alpha2") && n.contains(&"leg_alpha3") && !n.contains(&"leg_alpha4"));
        let p: Vec<f64> = l.parameters().iter().map(|q| 0.5 * (q.lower + q.upper)).collect();
        let d = l.to_robot(&p).unwrap();
        assert_eq!((d.leg.alpha[1], d.leg.alpha[2], d.leg.alpha[3]), (0.0, FRAC_PI_4, FRAC_PI_2));
        let err = ParameterLayout::new(s, &FixedAlphas::NONE.with(5, 0.0), &ParameterSettings::hrc());
        assert_eq!(err.unwrap_err().setting, "fixed_alphas");
    }

    #[test]
    fn validation_and_clamping() {
        let l = layout("6-RUS:G6P4", &ParameterSettings::hrc());
        let lo = lower(&l);
        let hi = upper(&l);
        let base = l.to_robot(&lo).unwrap();
        assert_eq!(l.to_robot(&hi[..5]), Err(ParamError::WrongLength { expected: 13, got: 5 }));
        for i in 0..l.len() {
            let w = hi[i] - lo[i];
            // Tiny excursions are clamped onto the bound.
            let mut p = lo.clone();
            p[i] = lo[i] - 0.5e-9 * w;
            assert_eq!(l.to_robot(&p).unwrap(), base, "{}", l.parameters()[i].name);
            assert!(l.validate(&p).is_ok());
            // Larger ones are errors naming the parameter.
            p[i] = lo[i] - 2e-9 * w;
            match l.to_robot(&p) {
                Err(ParamError::OutOfBounds { index, name, .. }) => {
                    assert_eq!((index, name), (i, l.parameters()[i].name))
                }
                other => panic!("{other:?}"),
            }
            let mut p = hi.clone();
            p[i] = hi[i] + 2e-9 * w;
            assert!(matches!(l.validate(&p), Err(ParamError::OutOfBounds { index, .. }) if index == i));
            p[i] = f64::NAN;
            assert!(matches!(l.to_robot(&p), Err(ParamError::NonFinite { index, .. }) if index == i));
            p[i] = f64::NEG_INFINITY;
            assert!(matches!(l.to_robot(&p), Err(ParamError::NonFinite { .. })));
        }
        let msg = l.to_robot(&[f64::NAN; 13]).unwrap_err().to_string();
        assert!(msg.contains("`scale`"), "{msg}");
    }

    #[test]
    fn reference_length_from_task_box() {
        // HRC reference points span x, y ∈ [−0.25, 0.25], z ∈ [0.85, 1.20] (docs/model.md §4.4).
        let st = ParameterSettings::hrc()
            .with_task_box(Vector3::new(-0.25, -0.25, 0.85), Vector3::new(0.25, 0.25, 1.20));
        assert!((st.reference_length - 2.075).abs() < 1e-12);
        assert!((st.task_center - Vector3::new(0.0, 0.0, 1.025)).norm() < 1e-15);
        let [lo, hi] = st.scale_bounds();
        assert!((lo - 0.002075).abs() < 1e-15 && (hi - 6.225).abs() < 1e-12);
        // Without absolute base limits only the task diagonal counts; a point task gives 1.
        let rel = ParameterSettings { base_position: [BaseCoordinate::Fixed; 3], ..st };
        let d = rel.with_task_box(Vector3::new(-0.25, -0.25, 0.85), Vector3::new(0.25, 0.25, 1.20));
        assert!((d.reference_length - 0.6225f64.sqrt()).abs() < 1e-15);
        assert!((d.reference_length - 0.789).abs() < 1e-3);
        assert_eq!(rel.with_task_box(Vector3::zeros(), Vector3::zeros()).reference_length, 1.0);
    }

    #[test]
    fn invalid_settings_are_rejected() {
        let s: Structure = "6-RUS:G1P1".parse().unwrap();
        let hrc = ParameterSettings::hrc();
        for (want, st) in [
            ("reference_length", ParameterSettings { reference_length: 0.0, ..hrc }),
            ("task_center", ParameterSettings { task_center: Vector3::new(f64::NAN, 0.0, 0.0), ..hrc }),
            ("scale", ParameterSettings { scale_limits: Some([0.0, 1.0]), ..hrc }),
            ("base_radius", ParameterSettings { base_radius: RadiusLimits::Absolute([0.5, 0.1]), ..hrc }),
            (
                "platform_radius",
                ParameterSettings { platform_radius: RadiusLimits::Absolute([-0.1, 0.1]), ..hrc },
            ),
            (
                "base_y",
                ParameterSettings {
                    base_position: [
                        BaseCoordinate::Fixed,
                        BaseCoordinate::Optimized(Some([1.0, 1.0])),
                        BaseCoordinate::Fixed,
                    ],
                    ..hrc
                },
            ),
            (
                "ee_rotation",
                ParameterSettings { ee_rotation: EeSetting::Fixed(Vector3::repeat(f64::INFINITY)), ..hrc },
            ),
        ] {
            let err = ParameterLayout::new(s, &FixedAlphas::NONE, &st).unwrap_err();
            assert_eq!(err.setting, want, "{err}");
        }
    }

    fn orthonormal(r: &Matrix3<f64>) -> bool {
        (r.transpose() * r - Matrix3::identity()).norm() < 1e-12 && (r.determinant() - 1.0).abs() < 1e-12
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]
        #[test]
        fn every_vector_in_bounds_maps_to_a_robot(
            pick in 0usize..1000,
            custom in any::<bool>(),
            mirror in any::<bool>(),
            u in prop::collection::vec(0.0f64..=1.0, 27),
        ) {
            let cat = Catalog::builtin();
            let admitted: Vec<_> = LegChain::ALL.iter().flat_map(|&c| cat.admitted(c)).collect();
            let entry = admitted[pick % admitted.len()];
            let structure = entry.with_mirror(mirror && entry.structure.base.number() == 6).unwrap();
            let st = if custom { everything() } else { ParameterSettings::hrc() };
            let l = ParameterLayout::new(structure, &entry.fixed_alphas, &st).unwrap();
            let p: Vec<f64> =
                l.parameters().iter().zip(&u).map(|(q, t)| q.lower + t * (q.upper - q.lower)).collect();
            let d = l.to_robot(&p).unwrap();
            prop_assert_eq!(d.structure, structure);
            let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
            prop_assert!(finite(&d.leg.a) && finite(&d.leg.d) && finite(&d.leg.alpha));
            prop_assert!(finite(d.base_position.as_slice()) && finite(d.base_rotation.as_slice()));
            prop_assert!(finite(d.ee_position.as_slice()) && finite(d.ee_rotation.as_slice()));
            prop_assert!(d.base.radius > 0.0 && d.platform.radius > 0.0);
            prop_assert!(d.base.pair_distance >= 0.0 && d.platform.pair_distance >= 0.0);
            prop_assert_eq!(d.leg.d[0], 0.0);
            let robot = Robot::new(&d);
            for f in robot.base_frames.iter().chain(&robot.platform_frames) {
                prop_assert!(orthonormal(&f.rot) && finite(f.pos.as_slice()));
            }
            prop_assert!(orthonormal(&robot.t_p_e.rot) && orthonormal(&robot.t_w_0.rot));
            prop_assert!((robot.gravity_base.norm() - 9.81).abs() < 1e-12);
        }
    }
}
