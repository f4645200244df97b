//! The built-in HRC pick-and-place task (docs/model.md §4.4, `--task hrc`).
//!
//! The human stands at the table (top at z = 0.8 m) under a ceiling-mounted robot whose base
//! origin is `(0, 0, z_b)`, `z_b ∈ [2.1, 3.1]` m. Reference points span the workspace
//! cylinder; the trajectory visits two pick/place poses P1, P2 and four assembly poses A1..A4
//! tilted 15° outward.

use nalgebra::Vector3;

use super::definition::{Task, TaskDefinition, TrajectoryDefinition, cylinder_points, pose_from_deg};
use super::limits::Limits;
use super::objectives::ObjectiveSettings;
use super::options::TaskOptions;
use super::spaces::{BodyMask, Cuboid, InstallationShape, Shape};
use super::trajectory::TrajectoryLimits;
use crate::dynamics::Payload;
use crate::robot::params::ParameterSettings;
use crate::robot::{GRAVITY_WORLD, Mounting};

/// The task file equal to the built-in task (docs/model.md §4.5), verbatim.
pub const HRC_TASK_TOML: &str = r#"[task]
mounting = "ceiling"
payload = { mass = 2.0, sphere_radius = 0.06 }
hrc_force = 140.0
[reference_points]
cylinder = { center = [0, 0, 0.85], radius = 0.25, height = 0.35, n_circle = 8, centers = true }
[trajectory]
ts = 0.01
v_max = 1.0
a_max = 3.0
jerk_time = 0.01
poses = { P1 = [-0.15, 0.2, 0.9, 0, 0, 0], P2 = [0.15, 0.2, 0.9, 0, 0, 0], A1 = [0.1, 0, 1, 0, 15, 20],
          A2 = [0, -0.1, 1, 15, 0, -20], A3 = [-0.1, 0, 1, 0, -15, 20], A4 = [0, 0.1, 1, -15, 0, -20] }
sequence = ["P1", "A1", "P2", "A2", "P1", "A3", "P2", "A4", "P1"]
[[installation_space]]
shape = "cuboid"
min = [-0.5, -0.5, 0.8]
max = [0.5, 0.5, 2.1]
bodies = [1, 2, 3, 4, 5, 6]
[[installation_space]]
shape = "cuboid"
min = [-1.0, -1.0, 2.1]
max = [1.0, 1.0, 3.1]
bodies = [0, 1, 2, 3, 4, 5, 6]
[interaction_space]
shape = "cuboid"
min = [-0.55, -0.55, 0.8]
max = [0.55, 0.55, 2.0]
[parameters]
base_position = { optimize = ["z"], min = [0, 0, 2.1], max = [0, 0, 3.1] }
base_rotation_z = true
base_radius = [0.10, 1.00]
platform_radius = [0.05, 0.30]
[limits]
condition = { max = 500.0, hard = true }
position_error = { max = 500e-6, hard = true, encoder_arcsec = 7.0 }
material_stress = { max = 0.5, hard = true }
detection_torque = { min = 5.0, hard = false }
clamping_angle = { min = 30.0, hard = false }
clamping_distance = { min = 0.03, hard = false }
actuator_torque = { max = 30.0, hard = false }
[objectives]
list = ["f1", "f2", "f3", "f4", "f5", "f6"]   # f1_mode = "sampled", f1_segments = "all" (defaults)
[options]   # also: self_collision, ik_random_starts, mode_selection (defaults)
assembly = "all"
design_optimization = true
collision_diameter = 0.040
installspace_segment_points = 3
"#;

/// Key poses of the HRC task (m; XYZ Euler deg, docs/model.md §4.4).
pub const HRC_KEY_POSES_DEG: [(&str, [f64; 6]); 6] = [
    ("P1", [-0.15, 0.20, 0.90, 0.0, 0.0, 0.0]),
    ("P2", [0.15, 0.20, 0.90, 0.0, 0.0, 0.0]),
    ("A1", [0.10, 0.0, 1.00, 0.0, 15.0, 20.0]),
    ("A2", [0.0, -0.10, 1.00, 15.0, 0.0, -20.0]),
    ("A3", [-0.10, 0.0, 1.00, 0.0, -15.0, 20.0]),
    ("A4", [0.0, 0.10, 1.00, -15.0, 0.0, -20.0]),
];

/// Visiting order P1–A1–P2–A2–P1–A3–P2–A4–P1 (docs/model.md §4.4).
pub const HRC_SEQUENCE: [&str; 9] = ["P1", "A1", "P2", "A2", "P1", "A3", "P2", "A4", "P1"];

/// The definition of the built-in HRC task (docs/model.md §4.4).
pub fn hrc_definition() -> TaskDefinition {
    let cuboid = |min: [f64; 3], max: [f64; 3]| {
        Cuboid::from_min_max(Vector3::from(min), Vector3::from(max)).map(Shape::Cuboid)
    };
    let lower = cuboid([-0.5, -0.5, 0.8], [0.5, 0.5, 2.1]);
    let upper = cuboid([-1.0, -1.0, 2.1], [1.0, 1.0, 3.1]);
    let interaction = cuboid([-0.55, -0.55, 0.8], [0.55, 0.55, 2.0]);
    let legs = BodyMask::from_bodies(&[1, 2, 3, 4, 5, 6]);
    let (Ok(lower), Ok(upper), Ok(interaction), Some(legs)) = (lower, upper, interaction, legs) else {
        unreachable!("constant HRC shapes are valid")
    };
    TaskDefinition {
        mounting: Mounting::Ceiling,
        gravity: GRAVITY_WORLD,
        payload: Payload::HRC,
        hrc_force: 140.0,
        reference_points: cylinder_points(Vector3::new(0.0, 0.0, 0.85), 0.25, 0.35, 8, true),
        trajectory: Some(TrajectoryDefinition {
            limits: TrajectoryLimits::HRC,
            poses: HRC_KEY_POSES_DEG.iter().map(|(n, x)| (n.to_string(), pose_from_deg(x))).collect(),
            sequence: HRC_SEQUENCE.iter().map(|s| s.to_string()).collect(),
        }),
        installation_space: vec![
            InstallationShape { shape: lower, bodies: legs },
            InstallationShape { shape: upper, bodies: BodyMask::ALL },
        ],
        interaction_space: Some(interaction),
        obstacles: Vec::new(),
        parameters: ParameterSettings::hrc(),
        limits: Limits::hrc(),
        objectives: ObjectiveSettings::default(),
        options: TaskOptions::hrc(),
    }
}

impl Task {
    /// The built-in HRC task (docs/model.md §4.4).
    pub fn hrc() -> Task {
        match Task::new(hrc_definition()) {
            Ok(t) => t,
            Err(e) => unreachable!("the built-in HRC task is valid: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Rotation3, Unit};

    use super::*;
    use crate::math::rot_xyz;
    use crate::robot::params::{BaseCoordinate, EeSetting, RadiusLimits};
    use crate::task::objectives::Objective;

    fn pos(x: &[f64; 6]) -> Vector3<f64> {
        Vector3::new(x[0], x[1], x[2])
    }

    #[test]
    fn reference_points_follow_the_cylinder_rule() {
        let t = Task::hrc();
        let r = t.reference_points();
        assert_eq!(r.len(), 18);
        for (k, z) in [(0, 0.85), (9, 1.20)] {
            assert_eq!(r[k], [0.0, 0.0, z, 0.0, 0.0, 0.0], "R{}", k + 1);
            for m in 0..8 {
                let th = (45.0 * m as f64).to_radians();
                let p = r[k + 1 + m];
                assert!((p[0] - 0.25 * th.cos()).abs() < 1e-16 && (p[1] - 0.25 * th.sin()).abs() < 1e-16);
                assert_eq!(p[2..], [z, 0.0, 0.0, 0.0], "R{}", k + 2 + m);
            }
        }
        assert_eq!(r[1][..2], [0.25, 0.0]);
    }

    #[test]
    fn ik_points_trajectory_and_reference_length() {
        let t = Task::hrc();
        let ik = t.ik_points();
        assert_eq!(ik.len(), 24);
        assert_eq!(ik[..18], *t.reference_points());
        let labels: Vec<String> = (0..24).map(|k| t.ik_point_label(k)).collect();
        let want: Vec<String> = (1..=18)
            .map(|k| format!("R{k}"))
            .chain(["P1", "A1", "P2", "A2", "A3", "A4"].map(String::from))
            .collect();
        assert_eq!(labels, want);
        let deg = |name: &str| pose_from_deg(&HRC_KEY_POSES_DEG.iter().find(|(n, _)| *n == name).unwrap().1);
        for (k, name) in ["P1", "A1", "P2", "A2", "A3", "A4"].into_iter().enumerate() {
            assert_eq!(ik[18 + k], deg(name), "{name}");
        }
        assert_eq!(ik[19][3..], [0.0, 15f64.to_radians(), 20f64.to_radians()]);

        let traj = t.trajectory().unwrap();
        assert!(!t.is_points_only());
        assert_eq!(traj.len(), 561);
        assert!((traj.duration() - 5.60).abs() < 1e-12);
        assert_eq!(traj.sequence(), &[0, 1, 2, 3, 0, 4, 2, 5, 0]);
        assert_eq!(t.key_pose_names(), ["P1", "A1", "P2", "A2", "A3", "A4"]);
        assert_eq!(*traj.limits(), TrajectoryLimits { v_max: 1.0, a_max: 3.0, jerk_time: 0.01, ts: 0.01 });
        for seg in traj.segments() {
            assert_eq!(seg.samples, 70);
            assert!((seg.t1_min - 0.349).abs() < 1e-3);
        }

        let p = t.parameters();
        assert!((p.reference_length - 2.075).abs() < 1e-12, "L_ref = {}", p.reference_length);
        assert!((p.task_center - Vector3::new(0.0, 0.0, 1.025)).norm() < 1e-15);
        let d_task = (t.task_box()[1] - t.task_box()[0]).norm();
        assert!((d_task - 0.789).abs() < 5e-4, "D_task = {d_task}");
        assert_eq!(*p, ParameterSettings::hrc().with_task_box(t.task_box()[0], t.task_box()[1]));
        let [lo, hi] = p.scale_bounds();
        assert!((lo - 0.002075).abs() < 1e-15 && (hi - 6.225).abs() < 1e-12);
        assert_eq!(p.mounting, Mounting::Ceiling);
        assert_eq!(p.base_position[2], BaseCoordinate::Optimized(Some([2.1, 3.1])));
        assert_eq!(p.base_position[..2], [BaseCoordinate::Fixed; 2]);
        assert_eq!(
            (p.base_radius, p.platform_radius),
            (RadiusLimits::Absolute([0.1, 1.0]), RadiusLimits::Absolute([0.05, 0.3]))
        );
        assert!(p.base_rotation_z && !p.base_tilt);
        assert_eq!(
            (p.ee_position, p.ee_rotation),
            (EeSetting::Fixed(Vector3::zeros()), EeSetting::Fixed(Vector3::zeros()))
        );
    }

    #[test]
    fn physical_settings_spaces_limits_objectives() {
        let t = Task::hrc();
        assert_eq!(t.mounting(), Mounting::Ceiling);
        assert_eq!(*t.gravity(), Vector3::new(0.0, 0.0, -9.81));
        assert_eq!(t.payload(), Payload { mass: 2.0, sphere_radius: 0.06 });
        assert_eq!(t.hrc_force(), 140.0);
        assert_eq!(t.inertial_model().payload.mass, 2.0);
        assert_eq!(t.inertial_model().yield_strength, 300e6);
        let s = t.spaces();
        assert_eq!(s.installation().len(), 2);
        assert!(s.obstacles().is_empty());
        // Base origin and A_i in the upper cuboid only; leg points in both.
        assert!(s.in_installation_space(&Vector3::new(0.9, -0.9, 2.5), 0));
        assert!(!s.in_installation_space(&Vector3::new(0.0, 0.0, 2.05), 0));
        assert!(s.in_installation_space(&Vector3::new(0.0, 0.0, 2.05), 4));
        assert!(!s.in_installation_space(&Vector3::new(0.6, 0.0, 2.05), 4));
        assert!(s.in_interaction_space(&Vector3::new(0.55, -0.55, 0.8)));
        assert!(!s.in_interaction_space(&Vector3::new(0.0, 0.0, 2.01)));
        assert_eq!(*t.limits(), Limits::hrc());
        assert_eq!(t.objectives().list, Objective::PAPER);
        assert_eq!(*t.options(), TaskOptions::hrc());
        assert_eq!(t.options().installspace_segment_points, 3);
        assert_eq!(t.constraints().iter().filter(|c| c.hard).count(), 9);
        // Every key pose lies in the workspace cylinder; P1, P2 on its rim.
        for x in t.trajectory().unwrap().key_poses() {
            let (r, z) = (x[0].hypot(x[1]), x[2]);
            assert!(r <= 0.25 + 1e-12 && (0.85..=1.2).contains(&z), "{x:?}");
        }
        assert!((pos(&t.ik_points()[18]).xy().norm() - 0.25).abs() < 1e-12);
        assert!((pos(&t.ik_points()[20]).xy().norm() - 0.25).abs() < 1e-12);
    }

    /// docs/model.md §4.4: `R_W_E = Rot(e_z × u_r, +15°)·Rz(ψ)` with ψ = +20°, −20°, +20°, −20°
    /// reproduces the table's XYZ angles of A1..A4, and the EE z axis tilts 15° outward.
    #[test]
    fn assembly_poses_match_the_tilt_rule() {
        for (name, psi) in [("A1", 20.0), ("A2", -20.0), ("A3", 20.0), ("A4", -20.0)] {
            let x = HRC_KEY_POSES_DEG.iter().find(|(n, _)| *n == name).unwrap().1;
            let u_r = Vector3::new(x[0], x[1], 0.0).normalize();
            let axis = Unit::new_normalize(Vector3::z().cross(&u_r));
            let rule = Rotation3::from_axis_angle(&axis, 15f64.to_radians()).into_inner()
                * Rotation3::from_axis_angle(&Vector3::z_axis(), f64::to_radians(psi)).into_inner();
            let table = rot_xyz(&Vector3::new(x[3], x[4], x[5]).map(f64::to_radians));
            assert!((rule - table).norm() < 1e-14, "{name}: {}", (rule - table).norm());
            let z = table.column(2);
            assert!((z.dot(&Vector3::z()).acos().to_degrees() - 15.0).abs() < 1e-12);
            assert!(z.dot(&u_r) > 0.25, "{name}: tilts outward");
        }
    }
}
