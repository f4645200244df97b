//! Per-thread scratch of the fitness pipeline (SPEC.md §10.2 rule 1): every buffer a particle
//! needs, sized once for one [`Model`] by [`Workspace::new`] and reset per particle, so that
//! [`super::evaluate`] performs no heap allocation after construction.
//!
//! Per-mode trajectory data is kept for the mode being evaluated only; the chosen mode's detail
//! is recomputed by [`super::evaluate_detail`].

use nalgebra::{Matrix3, Vector6};

use super::design::SectionAffine;
use super::detection::DetectionKernel;
use super::model::Model;
use super::pipeline::ModeRecord;
use super::reference::RefGeometry;
use super::selection::ModeSummary;
use crate::collision::{CollisionModel, DistanceRange, F3Distance, MAX_INTER_LEG_PAIRS, MAX_PAIRS};
use crate::dynamics::Wrench;
use crate::kinematics::assembly::{MAX_MODES, MAX_TRACKS};
use crate::kinematics::{AssemblyWorkspace, FrameMotion, TrajIkState};
use crate::math::Pose;
use crate::memory::{AllocError, bytes_of, try_vec, try_with_capacity};
use crate::task::{Spaces, Task, WorldToBase};

/// Joint angles (or rates) of all legs at one sample, `[leg][joint]`.
pub(super) type Joints = [[f64; 6]; 6];

/// Reference-point data of one leg track that every mode using the track shares (SPEC.md §2.3:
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

/// Joint state of the current mode at every evaluated sample (trajectory samples, or the IK
/// points of a points-only task).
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
}

impl SampleStore {
    fn try_new(n: usize) -> Result<Self, AllocError> {
        let joints = || try_vec("sample joint states", n, [[0.0; 6]; 6]);
        Ok(Self { len: 0, q: joints()?, qd: joints()?, qdd: joints()? })
    }

    /// Heap bytes for `n` samples: `q`, `q̇`, `q̈`.
    fn heap_bytes(n: usize) -> u64 {
        3 * bytes_of::<Joints>(n)
    }
}

/// Per-sample affine section decompositions of the dynamics results (SPEC.md §7.3) for the
/// design search of the current mode.
#[derive(Clone, Debug)]
pub(super) struct DesignStore {
    /// Cut wrenches `(f_k, n_k)` per sample and leg (`[k − 1]` = at `O_k`, frame k).
    pub cuts: Vec<[[SectionAffine<Wrench>; 6]; 6]>,
    /// Actuator torques `τ_a` per sample (Nm).
    pub tau: Vec<SectionAffine<Vector6<f64>>>,
    /// Translational block `M_x[1:3, 1:3]` per sample (kg).
    pub mass: Vec<SectionAffine<Matrix3<f64>>>,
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
        })
    }

    /// Heap bytes for `n` samples: per sample 36 cut wrenches, `τ_a` and `M_x`, each affine.
    fn heap_bytes(n: usize) -> u64 {
        bytes_of::<[[SectionAffine<Wrench>; 6]; 6]>(n)
            + bytes_of::<SectionAffine<Vector6<f64>>>(n)
            + bytes_of::<SectionAffine<Matrix3<f64>>>(n)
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

/// Per-thread scratch of [`super::evaluate`] for one model (SPEC.md §10.2 rule 1): allocated once
/// by [`Workspace::new`], reset per particle; no warm start carries over between particles.
#[derive(Clone, Debug)]
pub struct Workspace {
    /// Dimension of the model's parameter vector (a guard against mixing models).
    pub(super) dimension: usize,
    /// Model id the buffers were sized for.
    pub(super) model_id: u64,
    /// Canonical structure name, the prefix of the particle seed (SPEC.md §2.2).
    pub(super) structure_name: String,
    /// Task spaces in frame 0 of the current particle.
    pub(super) spaces: Spaces,
    /// IK points in frame 0 as pose vectors `x = [r_0_E; φ]`.
    pub(super) ik_x: Vec<[f64; 6]>,
    /// IK points in frame 0 as poses `T_0_E`.
    pub(super) ik_poses: Vec<Pose>,
    /// Assembly modes and leg tracks (SPEC.md §2.3).
    pub(super) assembly: AssemblyWorkspace,
    /// Per-track reference-point data (index [`crate::kinematics::track_id`]).
    pub(super) tracks: Vec<TrackData>,
    /// Track-composable geometry at the IK points (pair distances, installation, obstacles).
    pub(super) ref_geometry: RefGeometry,
    /// Per IK point of the current mode: `(‖J‖_F‖J⁻¹‖_F, cond(J_qa_x))`, cond NaN until needed.
    pub(super) ref_cond: Vec<(f64, f64)>,
    /// Collision model of the current particle (SPEC.md §6).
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
    /// f1 force directions and mode (SPEC.md §5.3).
    pub(super) kernel: DetectionKernel,
}

impl Workspace {
    /// `(assembly mode, stage)` of every mode evaluated for the last particle, ascending by
    /// mode (SPEC.md §2.3, §5.5): which modes got how far, e.g. into the trajectory group.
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

    /// Bytes of one workspace for `task` (SPEC.md §10.2 rule 1), the sum over its buffers:
    ///
    /// * fixed: the struct itself, two collision models, `MAX_MODES` mode records and
    ///   summaries, the f3 and pair tables, the structure name and the task's shapes;
    /// * per IK point `N`: the point poses, `MAX_TRACKS` assembly tracks (joint angles and leg
    ///   frames) and track data, the reference geometry (`4·MAX_PAIRS` pair distances and
    ///   `2·MAX_TRACKS + 2` excess/depth values), conditions and span angles;
    /// * per trajectory sample `M`: the end-effector motion in frame 0;
    /// * per evaluated sample `max(M, N)`: `q`, `q̇`, `q̈` and the affine design data (36 cut
    ///   wrenches, `τ_a`, `M_x`).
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
        self.ref_geometry.ready = false;
        self.modes.clear();
        self.summaries.clear();
        self.trajectory_frame = TrajectoryFrame::Pending;
        self.samples.len = 0;
    }
}
