//! Per-thread scratch of the fitness pipeline (docs/model.md §10.2 rule 1): every buffer a particle
//! needs, sized once for one [`Model`] by [`Workspace::new`] and reset per particle, so that
//! [`super::evaluate`] performs no heap allocation after construction.
//!
//! Per-mode trajectory data is kept for the mode being evaluated only; the chosen mode's detail
//! is recomputed by [`super::evaluate_detail`].

use nalgebra::{Matrix3, Vector6};

use super::design::SectionAffine;
use super::detection::DetectionKernel;
use super::link_design::LegCutBound;
use super::model::Model;
use super::particle::ModeRecord;
use super::selection::ModeSummary;
use crate::collision::{CollisionModel, DistanceRange, F3Distance, MAX_INTER_LEG_PAIRS, MAX_PAIRS};
use crate::dynamics::{LegState, Wrench};
use crate::kinematics::assembly::{MAX_MODES, MAX_TRACKS};
use crate::kinematics::{AssemblyWorkspace, FrameMotion, LegFrames, PkmJacobians, TrajIkState};
use crate::math::Pose;
use crate::memory::{AllocError, MemoryNeed, bytes_of, try_vec, try_with_capacity};
use crate::task::{Spaces, Task, WorldToBase};

/// Joint angles (or rates) of all legs at one sample, `[leg][joint]`.
pub(super) type Joints = [[f64; 6]; 6];

/// Reference-point data of one leg track that every mode using the track shares (docs/model.md §2.3:
/// per-leg checks run once per track and are composed per mode).
#[derive(Clone, Debug)]
pub(super) struct TrackData {
    /// Whether the data below is valid for the current particle.
    pub ready: bool,
    /// Per IK point: `cond(Φ_q,i)` above the leg-singularity limit.
    pub leg_singular: Vec<bool>,
    /// Per IK point: row 1 of the leg block `J_q,x,i` = the leg's row of `J_qa_x`.
    pub actuation_row: Vec<[f64; 6]>,
    /// Largest circular joint span over the IK points relative to its allowed span.
    pub span_ratio: f64,
}

impl TrackData {
    fn try_new(n_points: usize) -> Result<Self, AllocError> {
        Ok(Self {
            ready: false,
            leg_singular: try_vec("track singularity flags", n_points, false)?,
            actuation_row: try_vec("track actuation rows", n_points, [0.0; 6])?,
            span_ratio: f64::NAN,
        })
    }

    /// Heap bytes of one track's data for `n_points` IK points.
    fn heap_bytes(n_points: usize) -> u64 {
        bytes_of::<bool>(n_points) + bytes_of::<[f64; 6]>(n_points)
    }
}

/// Smallest §6.3 pair distance of one pair group at one IK point (m, `+∞` without pairs) and
/// whether every distance of the group was a number.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct GroupDistance {
    /// Smallest distance `d` (m).
    pub min: f64,
    /// False once a distance was NaN.
    pub finite: bool,
}

impl GroupDistance {
    /// No pair yet.
    pub(super) const EMPTY: Self = Self { min: f64::INFINITY, finite: true };
}

/// Geometry at the IK points that depends on at most two legs' tracks, computed once per particle
/// for every branch combination that a complete mode uses and composed per mode (docs/model.md
/// §2.3, per-track checks). Each table is filled when the first mode reaches its check.
///
/// The §6.2 pairs fall into groups by the legs of their bodies, the **slots**
/// ([`RefGeometry::slot`]): slot 0 base–platform pairs, then per leg and branch the pairs with
/// bodies of that leg only (intra-leg, leg–base, leg–platform), then per leg pair and branch
/// combination the inter-leg pairs — a mode's configuration at a point is the union of
/// [`RefGeometry::MODE_SLOTS`] slots.
#[derive(Clone, Debug)]
pub(super) struct RefGeometry {
    /// Whether the self-collision tables hold the current particle.
    pub collision_ready: bool,
    /// Whether the installation-space tables hold the current particle.
    pub installation_ready: bool,
    /// Whether the obstacle tables hold the current particle.
    pub obstacles_ready: bool,
    /// Per pair the legs of its two bodies (`NOT_A_LEG` of `geometry` for base and platform bodies).
    pub pair_legs: Vec<[u8; 2]>,
    /// Smallest distance per slot at point k: index `k·SLOTS + slot`.
    pub group_distance: Vec<GroupDistance>,
    /// The colliding pairs (`d < 0`) in pair order at every point: `(slot, d/−(r₁ + r₂))`.
    pub colliding: Vec<(u8, f64)>,
    /// `colliding[colliding_start[k]..colliding_start[k + 1]]` are the pairs of point k.
    pub colliding_start: Vec<usize>,
    /// Installation excess of the base points (body 0) at point k (m).
    pub base_excess: Vec<f64>,
    /// Installation excess of the bodies 1..6 of track t at point k: index `k·12 + t` (m).
    pub leg_excess: Vec<f64>,
    /// Obstacle depth of the base and platform bodies at point k (m).
    pub other_depth: Vec<f64>,
    /// Obstacle depth of the leg bodies of track t at point k: index `k·12 + t` (m).
    pub leg_depth: Vec<f64>,
}

impl RefGeometry {
    /// Slots per point: base–platform, 6 legs × 2 branches, 15 leg pairs × 4 branch combinations.
    pub(super) const SLOTS: usize = 1 + 6 * 2 + 15 * 4;
    /// Slots of one mode at one point: base–platform, one per leg, one per leg pair.
    pub(super) const MODE_SLOTS: usize = 1 + 6 + 15;

    /// Slot of the pairs whose bodies belong to legs `legs` (each 0..5 or `NOT_A_LEG` of
    /// `geometry`) on the branches `branches` of those legs.
    pub(super) fn slot(legs: [u8; 2], branches: [u8; 2]) -> usize {
        let leg = |k: usize| usize::from(legs[k]);
        let branch = |k: usize| usize::from(branches[k]);
        match (leg(0) < 6, leg(1) < 6) {
            (false, false) => 0,
            (true, false) => 1 + 2 * leg(0) + branch(0),
            (false, true) => 1 + 2 * leg(1) + branch(1),
            (true, true) if leg(0) == leg(1) => 1 + 2 * leg(0) + branch(0),
            (true, true) => {
                let ((a, ba), (b, bb)) = if leg(0) < leg(1) {
                    ((leg(0), branch(0)), (leg(1), branch(1)))
                } else {
                    ((leg(1), branch(1)), (leg(0), branch(0)))
                };
                // Leg pairs (a, b), a < b, in lexicographic order.
                let pair = a * (9 - a) / 2 + b - 1;
                13 + 4 * pair + ba + 2 * bb
            }
        }
    }

    /// The [`Self::MODE_SLOTS`] slots of the mode with leg branches `branches`.
    pub(super) fn mode_slots(branches: &[u8; 6]) -> [usize; Self::MODE_SLOTS] {
        let mut slots = [0; Self::MODE_SLOTS];
        let mut n = 1;
        for leg in 0..6u8 {
            slots[n] = Self::slot([leg, leg], [branches[usize::from(leg)]; 2]);
            n += 1;
        }
        for a in 0..6u8 {
            for b in a + 1..6 {
                slots[n] = Self::slot([a, b], [branches[usize::from(a)], branches[usize::from(b)]]);
                n += 1;
            }
        }
        slots
    }

    /// Tables for `n_points` IK points, or the [`AllocError`].
    pub(super) fn try_new(n_points: usize) -> Result<Self, AllocError> {
        let (per_pair, per_track, per_slot) = Self::table_lens(n_points);
        Ok(Self {
            collision_ready: false,
            installation_ready: false,
            obstacles_ready: false,
            pair_legs: try_with_capacity("pair legs", MAX_PAIRS)?,
            group_distance: try_vec("reference group distances", per_slot, GroupDistance::EMPTY)?,
            colliding: try_with_capacity("reference colliding pairs", per_pair)?,
            colliding_start: try_vec("reference colliding pairs", n_points + 1, 0)?,
            base_excess: try_vec("reference installation excess", n_points, 0.0)?,
            leg_excess: try_vec("reference installation excess", per_track, 0.0)?,
            other_depth: try_vec("reference obstacle depth", n_points, 0.0)?,
            leg_depth: try_vec("reference obstacle depth", per_track, 0.0)?,
        })
    }

    /// Heap bytes of the tables for `n_points` IK points.
    pub(super) fn heap_bytes(n_points: usize) -> u64 {
        let (per_pair, per_track, per_slot) = Self::table_lens(n_points);
        bytes_of::<[u8; 2]>(MAX_PAIRS)
            + bytes_of::<GroupDistance>(per_slot)
            + bytes_of::<(u8, f64)>(per_pair)
            + bytes_of::<usize>(n_points + 1)
            + bytes_of::<f64>(2 * n_points + 2 * per_track)
    }

    /// Lengths of the colliding-pair list (`n_points · MAX_PAIRS · 4` branch combinations), of
    /// the per-track tables (`n_points · MAX_TRACKS`) and of the per-slot table.
    fn table_lens(n_points: usize) -> (usize, usize, usize) {
        (
            n_points.saturating_mul(MAX_PAIRS * 4),
            n_points.saturating_mul(MAX_TRACKS),
            n_points.saturating_mul(Self::SLOTS),
        )
    }

    /// Forgets the tables of the previous particle.
    fn reset(&mut self) {
        self.collision_ready = false;
        self.installation_ready = false;
        self.obstacles_ready = false;
    }
}

/// Kinematics of the current mode at every evaluated sample (trajectory samples, or the IK
/// points of a points-only task), formed once by the trajectory group (docs/model.md §2.4, §2.5)
/// for every later use of the sample: the joint states, the legs' frames, and the Jacobians with
/// one LU of each leg block `Φ_q,i` — the one that gave `q̇`, `q̈` and the leg blocks `J_q,x,i` —,
/// `J_qa_x` (rows = legs) and its inverse `J_x_qa`; `J_qi_qa = J_q,x,i·J_x_qa` is
/// [`PkmJacobians::j_qi_qa`] and the platform blocks `J_P` reuse the same LUs
/// ([`PkmJacobians::platform_blocks`]). Bit for bit what the kinematics of the stored `q` give.
#[derive(Clone, Debug)]
pub(super) struct SampleStore {
    /// Samples stored (from 0).
    pub len: usize,
    /// `q` (rad, unwrapped).
    pub q: Vec<Joints>,
    /// `q̇` (rad/s).
    pub qd: Vec<Joints>,
    /// `q̈` (rad/s²).
    pub qdd: Vec<Joints>,
    /// Leg frames of `q` (leg base frames, [`crate::kinematics::leg_fk`]).
    pub frames: Vec<[LegFrames; 6]>,
    /// Jacobians at the sample's end-effector pose (`None` where they cannot be formed: a
    /// singular `Φ_q,i` or non-finite values at an IK point; trajectory samples always have them).
    pub jac: Vec<Option<PkmJacobians>>,
    /// Upper bound of `cond(J_qa_x)` per trajectory sample ([`TrajIkState::cond`]).
    pub cond_bound: Vec<f64>,
}

impl SampleStore {
    fn try_new(n: usize) -> Result<Self, AllocError> {
        let joints = || try_vec("sample joint states", n, [[0.0; 6]; 6]);
        Ok(Self {
            len: 0,
            q: joints()?,
            qd: joints()?,
            qdd: joints()?,
            frames: try_vec("sample leg frames", n, [LegFrames::default(); 6])?,
            jac: try_vec("sample Jacobians", n, None)?,
            cond_bound: try_vec("sample condition bounds", n, f64::NAN)?,
        })
    }

    /// Heap bytes for `n` samples: `q`, `q̇`, `q̈`, frames, Jacobians and condition bounds.
    fn heap_bytes(n: usize) -> u64 {
        3 * bytes_of::<Joints>(n)
            + bytes_of::<[LegFrames; 6]>(n)
            + bytes_of::<Option<PkmJacobians>>(n)
            + bytes_of::<f64>(n)
    }

    /// Leg states (`q`, `q̇`, `q̈` per leg) of stored sample `k`.
    #[inline]
    pub(super) fn states(&self, k: usize) -> [LegState; 6] {
        std::array::from_fn(|i| LegState { q: self.q[k][i], qd: self.qd[k][i], qdd: self.qdd[k][i] })
    }

    /// Actuator rates `q̇_a` (joint 1 of every leg, rad/s) of stored sample `k`.
    #[inline]
    pub(super) fn actuator_rates(&self, k: usize) -> Vector6<f64> {
        Vector6::from_fn(|i, _| self.qd[k][i][0])
    }
}

/// Per-sample affine section decompositions of the dynamics results (docs/model.md §7.3) for the
/// design search of the current mode.
#[derive(Clone, Debug)]
pub(super) struct DesignStore {
    /// Cut wrenches `(f_k, n_k)` per sample and leg (`[k − 1]` = at `O_k`, frame k).
    pub cuts: Vec<[[SectionAffine<Wrench>; 6]; 6]>,
    /// Actuator torques `τ_a` per sample (Nm).
    pub tau: Vec<SectionAffine<Vector6<f64>>>,
    /// Translational block `M_x[1:3, 1:3]` per sample (kg).
    pub mass: Vec<SectionAffine<Matrix3<f64>>>,
    /// Per sample and leg, bounds of the norms of the rated cuts' affine parts
    /// ([`LegCutBound`], for skipping legs in the stress scan).
    pub bounds: Vec<[LegCutBound; 6]>,
}

impl DesignStore {
    fn try_new(n: usize) -> Result<Self, AllocError> {
        let wrench = SectionAffine { fixed: Wrench::ZERO, per_mass: Wrench::ZERO, per_radial: Wrench::ZERO };
        let vector = SectionAffine {
            fixed: Vector6::zeros(),
            per_mass: Vector6::zeros(),
            per_radial: Vector6::zeros(),
        };
        let matrix = SectionAffine {
            fixed: Matrix3::zeros(),
            per_mass: Matrix3::zeros(),
            per_radial: Matrix3::zeros(),
        };
        Ok(Self {
            cuts: try_vec("design cut wrenches", n, [[wrench; 6]; 6])?,
            tau: try_vec("design actuator torques", n, vector)?,
            mass: try_vec("design mass blocks", n, matrix)?,
            bounds: try_vec("design cut bounds", n, [LegCutBound::ZERO; 6])?,
        })
    }

    /// Heap bytes for `n` samples: per sample 36 cut wrenches, `τ_a` and `M_x`, each affine, and
    /// the cut bounds of the six legs.
    fn heap_bytes(n: usize) -> u64 {
        bytes_of::<[[SectionAffine<Wrench>; 6]; 6]>(n)
            + bytes_of::<SectionAffine<Vector6<f64>>>(n)
            + bytes_of::<SectionAffine<Matrix3<f64>>>(n)
            + bytes_of::<[LegCutBound; 6]>(n)
    }
}

/// Upper bound of a canonical structure name in bytes (`6-RRRRRR:G6P4:mirror` and the like).
const MAX_STRUCTURE_NAME_BYTES: u64 = 64;

/// The counts that size a workspace.
struct Sizes {
    /// IK points `N`.
    n_points: usize,
    /// Trajectory samples `M` (0 for a points-only task).
    n_trajectory: usize,
    /// Evaluated samples `max(M, N)`.
    n_samples: usize,
}

impl Sizes {
    fn of(task: &Task) -> Self {
        let n_points = task.ik_points().len();
        let n_trajectory = task.trajectory().map_or(0, |t| t.len());
        Self { n_points, n_trajectory, n_samples: n_trajectory.max(n_points) }
    }
}

/// State of the world → base transformed trajectory of the current particle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum TrajectoryFrame {
    /// Not transformed yet (no mode reached the trajectory).
    Pending,
    /// `Workspace::trajectory` holds the samples in frame 0.
    Ready,
    /// A sample is invalid in frame 0 (Euler singularity or non-finite): numeric error.
    Failed,
}

/// Per-thread scratch of [`super::evaluate`] for one model (docs/model.md §10.2 rule 1): allocated once
/// by [`Workspace::new`], reset per particle; no warm start carries over between particles.
#[derive(Clone, Debug)]
pub struct Workspace {
    /// Dimension of the model's parameter vector (a guard against mixing models).
    pub(super) dimension: usize,
    /// Model id the buffers were sized for.
    pub(super) model_id: u64,
    /// Canonical structure name, the prefix of the particle seed (docs/model.md §2.2).
    pub(super) structure_name: String,
    /// Task spaces in frame 0 of the current particle.
    pub(super) spaces: Spaces,
    /// IK points in frame 0 as pose vectors `x = [r_0_E; φ]`.
    pub(super) ik_x: Vec<[f64; 6]>,
    /// IK points in frame 0 as poses `T_0_E`.
    pub(super) ik_poses: Vec<Pose>,
    /// Assembly modes and leg tracks (docs/model.md §2.3).
    pub(super) assembly: AssemblyWorkspace,
    /// Per-track reference-point data (index [`crate::kinematics::track_id`]).
    pub(super) tracks: Vec<TrackData>,
    /// Track-composable geometry at the IK points (pair distances, installation, obstacles).
    pub(super) ref_geometry: RefGeometry,
    /// Per IK point of the current mode: `(‖J‖_F‖J⁻¹‖_F, cond(J_qa_x))`, cond NaN until needed.
    pub(super) ref_cond: Vec<(f64, f64)>,
    /// Collision model of the current particle (docs/model.md §6).
    pub(super) collision: CollisionModel,
    /// Collision model with the enlarged capsules of the §7 re-check.
    pub(super) design_collision: CollisionModel,
    /// Results of the modes of the current particle, ascending by index.
    pub(super) modes: Vec<ModeRecord>,
    /// Selection summaries aligned with `modes`.
    pub(super) summaries: Vec<ModeSummary>,
    /// Trajectory samples in frame 0 (end-effector motion).
    pub(super) trajectory: Vec<FrameMotion>,
    /// Whether `trajectory` is valid for the current particle.
    pub(super) trajectory_frame: TrajectoryFrame,
    /// Joint states of the current mode.
    pub(super) samples: SampleStore,
    /// Trajectory IK state of the current mode.
    pub(super) ik_state: TrajIkState,
    /// f3 kernel output of one configuration.
    pub(super) f3_distances: Vec<F3Distance>,
    /// f3 distance range per inter-leg pair over the samples.
    pub(super) f3_ranges: Vec<DistanceRange>,
    /// f3 minimum per inter-leg pair over the samples inside the interaction space.
    pub(super) f3_values: Vec<f64>,
    /// Distances of all §6 pairs of one configuration (`colldist`).
    pub(super) pair_distances: Vec<f64>,
    /// Distance range per §6 pair over the samples (`colldist`).
    pub(super) pair_ranges: Vec<DistanceRange>,
    /// Affine section data of the design search.
    pub(super) design: DesignStore,
    /// Angle scratch of the circular spans (one value per IK point).
    pub(super) angles: Vec<f64>,
    /// f1 force directions and mode (docs/model.md §5.3).
    pub(super) kernel: DetectionKernel,
}

impl Workspace {
    /// `(assembly mode, stage)` of every mode evaluated for the last particle, ascending by
    /// mode (docs/model.md §2.3, §5.5): which modes got how far, e.g. into the trajectory group.
    pub fn mode_stages(&self) -> impl Iterator<Item = (u8, super::Stage)> + '_ {
        self.modes.iter().map(|m| (m.index, m.penalty.stage()))
    }

    /// Scratch for particles of `model`, sized by its IK points, trajectory samples, pair and mode
    /// counts.
    ///
    /// # Panics
    /// If the buffers cannot be allocated (a panic, which the server's batch path turns into a
    /// `numeric_error` record, instead of the process abort of `vec!`); callers check
    /// [`crate::memory::MemoryBudget`] at load, and [`Workspace::try_new`] returns the error.
    pub fn new(model: &Model) -> Self {
        Self::try_new(model).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Like [`Workspace::new`], or the [`AllocError`] when a buffer sized by the task cannot be
    /// allocated.
    pub fn try_new(model: &Model) -> Result<Self, AllocError> {
        let task = model.task();
        let Sizes { n_points, n_trajectory, n_samples } = Sizes::of(task);
        // Reserve the frame-0 spaces once (the transform keeps the shape counts).
        let mut spaces = Spaces::default();
        task.spaces().to_base_into(&WorldToBase::identity(), &mut spaces);
        let settings = task.objectives();
        let mut tracks = try_with_capacity("track data", MAX_TRACKS)?;
        for _ in 0..MAX_TRACKS {
            tracks.push(TrackData::try_new(n_points)?);
        }
        Ok(Workspace {
            dimension: model.dimension(),
            model_id: model.id(),
            structure_name: model.structure().short_name(),
            spaces,
            ik_x: try_vec("IK point poses", n_points, [0.0; 6])?,
            ik_poses: try_vec("IK point poses", n_points, Pose::IDENTITY)?,
            assembly: AssemblyWorkspace::try_new(n_points)?,
            tracks,
            ref_geometry: RefGeometry::try_new(n_points)?,
            ref_cond: try_vec("reference conditions", n_points, (0.0, 0.0))?,
            collision: CollisionModel::new(),
            design_collision: CollisionModel::new(),
            modes: Vec::with_capacity(MAX_MODES),
            summaries: Vec::with_capacity(MAX_MODES),
            trajectory: try_vec("trajectory in frame 0", n_trajectory, FrameMotion::default())?,
            trajectory_frame: TrajectoryFrame::Pending,
            samples: SampleStore::try_new(n_samples)?,
            ik_state: TrajIkState::new(),
            f3_distances: vec![F3Distance::default(); MAX_INTER_LEG_PAIRS],
            f3_ranges: vec![DistanceRange::EMPTY; MAX_INTER_LEG_PAIRS],
            f3_values: vec![f64::INFINITY; MAX_INTER_LEG_PAIRS],
            pair_distances: vec![0.0; MAX_PAIRS],
            pair_ranges: vec![DistanceRange::EMPTY; MAX_PAIRS],
            design: DesignStore::try_new(n_samples)?,
            angles: try_vec("span angles", n_points, 0.0)?,
            kernel: DetectionKernel::new(task.hrc_force(), settings.f1_mode),
        })
    }

    /// Memory `model` needs for `threads` evaluation threads (docs/model.md §10.2 rule 1): one
    /// workspace per thread ([`Workspace::bytes_for`]) plus the model with its task. Check it with
    /// [`crate::memory::MemoryBudget::check`] before evaluating.
    pub fn memory_need(model: &Model, threads: usize) -> MemoryNeed {
        let task = model.task();
        MemoryNeed {
            threads,
            samples: task.trajectory().map_or(0, |t| t.len()),
            ik_points: task.ik_points().len(),
            workspace_bytes: Self::bytes_for(task),
            model_bytes: size_of::<Model>() as u64 + task.heap_bytes(),
        }
    }

    /// Bytes of one workspace for `task` (docs/model.md §10.2 rule 1), the sum over its buffers:
    ///
    /// * fixed: the struct itself, two collision models, `MAX_MODES` mode records and
    ///   summaries, the f3 and pair tables, the structure name and the task's shapes;
    /// * per IK point `N`: the point poses, `MAX_TRACKS` assembly tracks (joint angles and leg
    ///   frames) and track data, the reference geometry (`4·MAX_PAIRS` colliding-pair entries,
    ///   [`RefGeometry::SLOTS`] group distances and `2·MAX_TRACKS + 2` excess/depth values),
    ///   conditions and span angles;
    /// * per trajectory sample `M`: the end-effector motion in frame 0;
    /// * per evaluated sample `max(M, N)`: `q`, `q̇`, `q̈`, the leg frames, the Jacobians, the
    ///   condition bound and the affine design data (36 cut wrenches, `τ_a`, `M_x`, cut bounds).
    ///
    /// Modes do not multiply it: the per-mode data is kept for the mode being evaluated only.
    pub fn bytes_for(task: &Task) -> u64 {
        let Sizes { n_points, n_trajectory, n_samples } = Sizes::of(task);
        let fixed = size_of::<Workspace>() as u64
            + 2 * CollisionModel::HEAP_BYTES
            + bytes_of::<ModeRecord>(MAX_MODES)
            + bytes_of::<ModeSummary>(MAX_MODES)
            + bytes_of::<F3Distance>(MAX_INTER_LEG_PAIRS)
            + bytes_of::<DistanceRange>(MAX_INTER_LEG_PAIRS + MAX_PAIRS)
            + bytes_of::<f64>(MAX_INTER_LEG_PAIRS + MAX_PAIRS)
            + bytes_of::<TrackData>(MAX_TRACKS)
            + task.spaces().heap_bytes()
            + MAX_STRUCTURE_NAME_BYTES;
        let per_points = bytes_of::<[f64; 6]>(n_points)
            + bytes_of::<Pose>(n_points)
            + AssemblyWorkspace::heap_bytes(n_points)
            + MAX_TRACKS as u64 * TrackData::heap_bytes(n_points)
            + RefGeometry::heap_bytes(n_points)
            + bytes_of::<(f64, f64)>(n_points)
            + bytes_of::<f64>(n_points);
        let per_samples = SampleStore::heap_bytes(n_samples) + DesignStore::heap_bytes(n_samples);
        fixed + per_points + bytes_of::<FrameMotion>(n_trajectory) + per_samples
    }

    /// Whether the buffers were sized for `model` (same id — which covers the structure name —,
    /// dimension and point/sample counts).
    pub(super) fn fits(&self, model: &Model) -> bool {
        let task = model.task();
        self.model_id == model.id()
            && self.dimension == model.dimension()
            && self.ik_x.len() == task.ik_points().len()
            && self.trajectory.len() == task.trajectory().map_or(0, |t| t.len())
    }

    /// Forgets everything of the previous particle.
    pub(super) fn reset(&mut self) {
        for t in &mut self.tracks {
            t.ready = false;
        }
        self.ref_geometry.reset();
        self.modes.clear();
        self.summaries.clear();
        self.trajectory_frame = TrajectoryFrame::Pending;
        self.samples.len = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::testing::{VALID, custom_model, hrc_model};
    use crate::evaluation::{Stage, evaluate};
    use crate::memory::MemoryBudget;

    /// Heap bytes of the buffers sized by the sample counts, from their capacities.
    fn sample_buffer_bytes(ws: &Workspace) -> u64 {
        let s = &ws.samples;
        bytes_of::<Joints>(s.q.capacity() + s.qd.capacity() + s.qdd.capacity())
            + bytes_of::<[LegFrames; 6]>(s.frames.capacity())
            + bytes_of::<Option<PkmJacobians>>(s.jac.capacity())
            + bytes_of::<f64>(s.cond_bound.capacity())
            + bytes_of::<[[SectionAffine<Wrench>; 6]; 6]>(ws.design.cuts.capacity())
            + bytes_of::<SectionAffine<Vector6<f64>>>(ws.design.tau.capacity())
            + bytes_of::<SectionAffine<Matrix3<f64>>>(ws.design.mass.capacity())
            + bytes_of::<[LegCutBound; 6]>(ws.design.bounds.capacity())
            + bytes_of::<FrameMotion>(ws.trajectory.capacity())
    }

    /// `bytes_for` charges exactly what the sample-sized buffers hold: the HRC task sampled at
    /// 10 ms and at 5 ms (same IK points) differ by the capacities of those buffers.
    #[test]
    fn bytes_for_matches_the_buffers() {
        let coarse = hrc_model();
        let fine = custom_model(|d| d.trajectory.as_mut().unwrap().limits.ts = 0.005);
        let (wc, wf) = (Workspace::new(&coarse), Workspace::new(&fine));
        let n_points = coarse.task().ik_points().len();
        assert_eq!(fine.task().ik_points().len(), n_points);
        for (model, ws) in [(&coarse, &wc), (&fine, &wf)] {
            let caps =
                (ws.ik_x.capacity(), ws.ik_poses.capacity(), ws.angles.capacity(), ws.ref_cond.capacity());
            assert_eq!(caps, (n_points, n_points, n_points, n_points));
            assert_eq!(ws.tracks.len(), MAX_TRACKS);
            assert!(ws.tracks.iter().all(|t| t.leg_singular.capacity() == n_points));
            let n = model.task().trajectory().unwrap().len();
            assert_eq!(
                (ws.samples.q.capacity(), ws.design.cuts.capacity(), ws.trajectory.capacity()),
                (n, n, n)
            );
            assert_eq!(Workspace::memory_need(model, 1).workspace_bytes, Workspace::bytes_for(model.task()));
        }
        assert!(fine.task().trajectory().unwrap().len() > coarse.task().trajectory().unwrap().len());
        let charged = Workspace::bytes_for(fine.task()) - Workspace::bytes_for(coarse.task());
        assert_eq!(charged, sample_buffer_bytes(&wf) - sample_buffer_bytes(&wc));
    }

    #[test]
    fn fits_only_its_model_and_reset_forgets_the_particle() {
        let (model, other) = (hrc_model(), custom_model(|d| d.trajectory = None));
        let mut ws = Workspace::new(&model);
        assert!(ws.fits(&model) && !ws.fits(&other));
        assert_eq!(evaluate(&model, &VALID[0], &mut ws).stage, Stage::Valid);
        assert!(!ws.modes.is_empty() && ws.modes.len() == ws.summaries.len());
        assert!(ws.tracks.iter().any(|t| t.ready) && ws.samples.len > 0);
        assert_eq!(ws.trajectory_frame, TrajectoryFrame::Ready);
        ws.reset();
        assert!(ws.modes.is_empty() && ws.summaries.is_empty() && ws.samples.len == 0);
        assert!(ws.tracks.iter().all(|t| !t.ready) && !ws.ref_geometry.collision_ready);
        assert_eq!(ws.trajectory_frame, TrajectoryFrame::Pending);
        // Another model's workspace is rebuilt by the pipeline, not misindexed.
        let mut wrong = Workspace::new(&other);
        assert_eq!(evaluate(&model, &VALID[0], &mut wrong).stage, Stage::Valid);
        assert!(wrong.fits(&model));
    }

    /// Every leg set and branch combination has its own slot, and a mode's slots are the ones
    /// of its pairs' legs on its branches.
    #[test]
    fn pair_group_slots() {
        const NOT: u8 = u8::MAX;
        let mut seen = [false; RefGeometry::SLOTS];
        let mut mark = |legs: [u8; 2], branches: [u8; 2]| {
            let s = RefGeometry::slot(legs, branches);
            assert!(!seen[s], "slot {s} twice: {legs:?} {branches:?}");
            seen[s] = true;
        };
        mark([NOT, NOT], [0, 0]);
        for leg in 0..6 {
            for b in 0..2 {
                mark([leg, leg], [b, b]);
            }
        }
        for a in 0..6 {
            for b in a + 1..6 {
                for (ba, bb) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    mark([a, b], [ba, bb]);
                }
            }
        }
        assert!(seen.iter().all(|&s| s));
        // A leg with a base or platform body shares the leg's slot; pair order does not matter.
        assert_eq!(RefGeometry::slot([3, NOT], [1, 0]), RefGeometry::slot([3, 3], [1, 1]));
        assert_eq!(RefGeometry::slot([NOT, 3], [0, 1]), RefGeometry::slot([3, 3], [1, 1]));
        assert_eq!(RefGeometry::slot([4, 1], [1, 0]), RefGeometry::slot([1, 4], [0, 1]));
        for index in 0..64u8 {
            let branches: [u8; 6] = std::array::from_fn(|i| (index >> i) & 1);
            let slots = RefGeometry::mode_slots(&branches);
            let mut expect = vec![0];
            for a in 0..6u8 {
                for b in a..6u8 {
                    let (ba, bb) = (branches[usize::from(a)], branches[usize::from(b)]);
                    expect.push(RefGeometry::slot([a, b], [ba, bb]));
                }
            }
            let (mut got, mut expect) = (slots.to_vec(), expect);
            got.sort_unstable();
            expect.sort_unstable();
            assert_eq!(got, expect, "mode {index}");
        }
    }

    #[test]
    fn sample_states_and_actuator_rates() {
        let mut store = SampleStore::try_new(2).unwrap();
        for i in 0..6 {
            for j in 0..6 {
                let x = (10 * i + j) as f64;
                (store.q[1][i][j], store.qd[1][i][j], store.qdd[1][i][j]) = (x, -x, 0.5 * x);
            }
        }
        let states = store.states(1);
        for i in 0..6 {
            assert_eq!(
                (states[i].q, states[i].qd, states[i].qdd),
                (store.q[1][i], store.qd[1][i], store.qdd[1][i])
            );
        }
        assert_eq!(store.actuator_rates(1), Vector6::from_fn(|i, _| -10.0 * i as f64));
        assert_eq!(store.actuator_rates(0), Vector6::zeros());
    }

    /// `6-RUS:G6P4` on the HRC task sampled every `ts` seconds.
    fn sampled_model(ts: &str) -> Model {
        let ts: f64 = ts.parse().expect("sample time");
        custom_model(|d| d.trajectory.as_mut().expect("HRC trajectory").limits.ts = ts)
    }

    #[test]
    fn budget_grows_linearly_in_samples_and_threads() {
        let needs: Vec<MemoryNeed> = ["0.01", "0.005", "0.001"]
            .iter()
            .map(|ts| Workspace::memory_need(&sampled_model(ts), 1))
            .collect();
        let (m, w): (Vec<i128>, Vec<i128>) =
            needs.iter().map(|n| (n.samples as i128, n.workspace_bytes as i128)).unzip();
        assert_eq!(m[0], 561, "docs/model.md §4.4 sample count");
        assert!(m[0] < m[1] && m[1] < m[2]);
        // w(M) = a + b·M once M exceeds the IK point count: equal slopes between the three tasks.
        assert_eq!((w[1] - w[0]) * (m[2] - m[1]), (w[2] - w[1]) * (m[1] - m[0]));
        let per_sample = (w[1] - w[0]) / (m[1] - m[0]);
        assert!(per_sample > 5_000, "{per_sample} bytes per sample");
        let model = sampled_model("0.01");
        let one = Workspace::memory_need(&model, 1);
        for threads in [2, 3, 8] {
            let need = Workspace::memory_need(&model, threads);
            assert_eq!(need.total() - one.total(), (threads as u64 - 1) * one.workspace_bytes);
        }
        assert!(one.model_bytes > 561 * 100 && one.model_bytes < one.workspace_bytes);
    }

    #[test]
    fn small_task_fits_and_huge_task_is_refused_with_the_numbers() {
        let small = Workspace::memory_need(&sampled_model("0.01"), 2);
        MemoryBudget::new(64 << 20).check(small).unwrap();
        let huge = Workspace::memory_need(&sampled_model("1e-5"), 2);
        assert!(huge.samples > 500_000, "{huge:?}");
        let e = MemoryBudget::new(1 << 30).check(huge).unwrap_err();
        assert_eq!(e.need, huge);
        let text = e.to_string();
        for part in
            [format!("{} trajectory samples", huge.samples), "2 threads".into(), "limit 1.1 GB".into()]
        {
            assert!(text.contains(&part), "{part:?} missing in {text}");
        }
    }

    #[test]
    fn workspace_buffers_match_the_formula() {
        // The sample-sized stores dominate: their capacities are what the formula charges.
        let model = sampled_model("0.001");
        let ws = Workspace::new(&model);
        let need = Workspace::memory_need(&model, 1);
        let n = need.samples;
        assert_eq!((ws.samples.q.capacity(), ws.design.cuts.capacity(), ws.trajectory.capacity()), (n, n, n));
        assert_eq!(ws.ref_geometry.colliding.capacity(), need.ik_points * crate::collision::MAX_PAIRS * 4);
        let sample_bytes = 3 * bytes_of_slice(&ws.samples.q)
            + bytes_of_slice(&ws.samples.frames)
            + bytes_of_slice(&ws.samples.jac)
            + bytes_of_slice(&ws.samples.cond_bound)
            + bytes_of_slice(&ws.design.cuts)
            + bytes_of_slice(&ws.design.tau)
            + bytes_of_slice(&ws.design.mass)
            + bytes_of_slice(&ws.design.bounds)
            + bytes_of_slice(&ws.trajectory);
        assert!(
            sample_bytes < need.workspace_bytes && need.workspace_bytes < sample_bytes + (4 << 20),
            "{need:?}"
        );
    }

    fn bytes_of_slice<T>(v: &Vec<T>) -> u64 {
        crate::memory::bytes_of::<T>(v.capacity())
    }
}
