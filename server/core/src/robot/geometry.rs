//! A concrete robot: numeric leg tables, attachment frames, mounting and gravity
//! (docs/model.md §1.2–§1.5). Built once per particle from a [`RobotDescription`];
//! kinematics and dynamics only read it.

use nalgebra::Vector3;

use super::chain::LegDh;
use super::coupling::CouplingParams;
use super::structure::Structure;
use crate::math::{Pose, rot_x, rot_xyz};

/// Standard gravity in the world frame (m/s², docs/model.md §0.2).
pub const GRAVITY_WORLD: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// How the base is installed (docs/model.md §1.5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mounting {
    /// Base on the floor, base z up.
    #[default]
    Floor,
    /// Base under the ceiling, base z down (`R_mount = Rx(π)`).
    Ceiling,
}

impl Mounting {
    /// `R_mount` and, identically, `R_flip` of the end effector (docs/model.md §1.5).
    pub fn flip(self) -> nalgebra::Matrix3<f64> {
        match self {
            Mounting::Floor => nalgebra::Matrix3::identity(),
            Mounting::Ceiling => rot_x(std::f64::consts::PI),
        }
    }
}

/// Physical parameters of one robot (SI units, rad).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotDescription {
    /// Structure (chain, couplings, mirror).
    pub structure: Structure,
    /// MDH table of leg 1 (legs 2, 4, 6 are mirrored from it when `structure.mirror`).
    pub leg: LegDh,
    /// Base coupling parameters (`r_b`, `d_b`, γ).
    pub base: CouplingParams,
    /// Platform coupling parameters (`r_p`, `d_p`, ψ).
    pub platform: CouplingParams,
    /// Floor or ceiling.
    pub mounting: Mounting,
    /// Base origin in the world `r_W_0` (m).
    pub base_position: Vector3<f64>,
    /// Base orientation `φ_b` = (tilt x, tilt y, rotation z), XYZ Euler (rad).
    pub base_rotation: Vector3<f64>,
    /// End-effector position in the platform frame `r_P_E` (m).
    pub ee_position: Vector3<f64>,
    /// End-effector rotation `φ_PE`, XYZ Euler (rad), before `R_flip`.
    pub ee_rotation: Vector3<f64>,
    /// Gravity in the world frame (m/s²).
    pub gravity: Vector3<f64>,
}

/// The kinematic model of one concrete robot.
#[derive(Clone, Debug, PartialEq)]
pub struct Robot {
    /// Structure identity.
    pub structure: Structure,
    /// MDH table per leg (mirror applied).
    pub legs: [LegDh; 6],
    /// Leg base frames `T_0_Ai`.
    pub base_frames: [Pose; 6],
    /// Platform coupling frames `T_P_Bi` (required orientation of leg frame 6).
    pub platform_frames: [Pose; 6],
    /// Platform → end effector `T_P_E = (R(φ_PE)·R_flip, r_P_E)`.
    pub t_p_e: Pose,
    /// World → base `T_W_0`.
    pub t_w_0: Pose,
    /// Gravity in the base frame `g_0 = R_W_0ᵀ g_W` (m/s²).
    pub gravity_base: Vector3<f64>,
    /// Gravity in each leg base frame `g_i = R_0_Aiᵀ g_0` (m/s²).
    pub gravity_legs: [Vector3<f64>; 6],
    /// Mounting.
    pub mounting: Mounting,
    /// Base coupling parameters.
    pub base: CouplingParams,
    /// Platform coupling parameters.
    pub platform: CouplingParams,
}

impl Robot {
    /// Builds the robot geometry (docs/model.md §1.3–§1.5).
    pub fn new(desc: &RobotDescription) -> Robot {
        let s = desc.structure;
        let mirrored = desc.leg.mirrored();
        let legs = std::array::from_fn(|i| if s.mirror && i % 2 == 1 { mirrored } else { desc.leg });
        let base_frames = s.base.frames(&desc.base);
        let platform_frames = s.platform.frames(&desc.platform);
        let flip = desc.mounting.flip();
        let t_p_e = Pose::new(rot_xyz(&desc.ee_rotation) * flip, desc.ee_position);
        let t_w_0 = Pose::new(flip * rot_xyz(&desc.base_rotation), desc.base_position);
        let gravity_base = t_w_0.rot.transpose() * desc.gravity;
        let gravity_legs = base_frames.map(|f| f.rot.transpose() * gravity_base);
        Robot {
            structure: s,
            legs,
            base_frames,
            platform_frames,
            t_p_e,
            t_w_0,
            gravity_base,
            gravity_legs,
            mounting: desc.mounting,
            base: desc.base,
            platform: desc.platform,
        }
    }

    /// Target of leg i's frame 6 in its base frame:
    /// `T_Ai_Bi(x) = T_0_Ai⁻¹·T_0_P·T_P_Bi` with `T_0_P = T_0_E·T_P_E⁻¹` (docs/model.md §2.2).
    #[inline]
    pub fn leg_target(&self, leg: usize, t_0_p: &Pose) -> Pose {
        self.base_frames[leg].inverse().compose(&t_0_p.compose(&self.platform_frames[leg]))
    }

    /// Platform pose from the end-effector pose: `T_0_P = T_0_E·T_P_E⁻¹` (docs/model.md §2.5).
    #[inline]
    pub fn platform_pose(&self, t_0_e: &Pose) -> Pose {
        t_0_e.compose(&self.t_p_e.inverse())
    }
}

/// Joint limits applied to every leg, joints 1..6 (rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lower limits (rad).
    pub lower: [f64; 6],
    /// Upper limits (rad).
    pub upper: [f64; 6],
}

impl JointLimits {
    /// Whether every joint of every leg lies within the limits.
    pub fn contains(&self, q: &[[f64; 6]; 6]) -> bool {
        q.iter().all(|leg| self.contains_leg(leg))
    }

    /// Whether the joints of one leg lie within the limits.
    pub fn contains_leg(&self, q: &[f64; 6]) -> bool {
        (0..6).all(|j| q[j] >= self.lower[j] && q[j] <= self.upper[j])
    }
}
