//! Penalty bands of docs/model.md §5.2 reached by real particles: per stage one particle that ends in
//! that stage on the built-in HRC task or a small variant of it, with `fval` inside the stage's
//! band.
//!
//! Particles are either committed valid particles (`prfit_testkit::valid`) under a tightened,
//! switched or added limit, or vectors found once by a seeded random search on the HRC task
//! (noted at each constant). Stages covered elsewhere (code 0 in `valid_particles.rs`; 14–16, 19,
//! 27, 36, 44, 45 in the core's pipeline tests) or unreachable (37, 40, 41: no task defines their
//! limits) have no test here.

use nalgebra::Vector3;
use prfit_core::evaluation::{Evaluation, Model, Penalty, Stage, Workspace, evaluate};
use prfit_core::task::hrc::hrc_definition;
use prfit_core::task::{
    AssemblyFilter, Limit, Objective, Shape, Sphere, Task, TaskDefinition, TrajectoryDefinition,
    TrajectoryLimits, pose_from_deg,
};
use prfit_testkit::valid::VALID;

/// Particles of the HRC task found by a seeded biased random search with hill climbing over
/// 6-RURU:G3P3, 6-RURU:G5P5, 6-RUS:G6P4 and 6-RRRS:G6P4 (`SplitMix64` seed 3): the first particle
/// that ended in the named stage.
mod found {
    /// `ref_ik_failed` (discovery fails at the first point: `n_fail = N`).
    pub const REF_IK_FAILED_RURU_G3P3: [f64; 12] = [
        1.845380136822862,
        0.10691621014361315,
        0.7113570224696081,
        -0.13412450176557383,
        1.097100931697222,
        0.02296396891260075,
        -0.0021497463367946674,
        -0.01777405101395881,
        2.273151287025188,
        1.3658646975753221,
        0.509500616013865,
        0.11121083474138833,
    ];
    /// `ref_coupling_unreachable`.
    pub const REF_COUPLING_UNREACHABLE_RURU_G5P5: [f64; 14] = [
        1.8415621682843546,
        0.1177730379194878,
        0.2618016663698215,
        0.35638006777671827,
        0.018140146280176038,
        0.015336793641046604,
        0.04039296702059754,
        0.021195272609141398,
        2.8485601985594355,
        1.4112291896870461,
        0.23505548522769962,
        0.22976118520520322,
        0.5426554733273017,
        0.41200439021358964,
    ];
    /// `ref_self_collision`.
    pub const REF_SELF_COLLISION_RUS_G6P4: [f64; 13] = [
        1.9893711387105084,
        -0.16477594675520318,
        0.7719458793233762,
        0.4984984004874926,
        1.4051347095140128,
        -0.048523808003874215,
        0.004515657563209619,
        2.3957513358117164,
        -2.166907675221569,
        0.4579409357870894,
        0.1893684816938126,
        0.6274007815238313,
        0.7404865943158407,
    ];
    /// `ref_installation_space`.
    pub const REF_INSTALLATION_SPACE_RRRS_G6P4: [f64; 16] = [
        1.923732398457153,
        -0.13163628276621073,
        -0.17685363256839942,
        0.6347174825650587,
        1.497147162327065,
        1.4982592475488865,
        1.1463462316828326,
        -0.04278241418877741,
        -0.0200323576948754,
        -0.08486913294164591,
        2.5469711489198845,
        0.5999250469046784,
        0.3931466237906567,
        0.11165385653307171,
        0.2622191042103542,
        0.708810931964958,
    ];
    /// `ref_position_error`.
    pub const REF_POSITION_ERROR_RRRS_G6P4: [f64; 16] = [
        1.923732398457153,
        -0.13163628276621073,
        -0.17685363256839942,
        0.6501790824340891,
        1.4678185314241583,
        1.5434634148061401,
        1.0933980378644106,
        -0.04278241418877741,
        0.049563532160963715,
        -0.17745390501872335,
        2.5168720999799654,
        0.6170455078150563,
        0.38240835654232813,
        0.117145615245352,
        0.2312671054936935,
        0.7151213826415321,
    ];
    /// `ref_condition`.
    pub const REF_CONDITION_RURU_G5P5: [f64; 14] = [
        2.4157445524223826,
        -0.2151959790055664,
        0.451848028700984,
        -0.41144408403307237,
        0.06249126698385431,
        0.009292364626914438,
        0.01734179916995188,
        -0.01682061966969374,
        2.708438039338003,
        -0.8680066923488814,
        0.3146982583862741,
        0.052026238383828784,
        0.8717840599646951,
        0.7331848870353752,
    ];
    /// `ref_actuation_singularity` (`alpha2 = 0`: `cond(J_qa_x) > 1e12` at every point).
    pub const REF_ACTUATION_SINGULARITY_RURU_G5P5: [f64; 14] = [
        2.521153014666196,
        -0.19178670724012953,
        0.451848028700984,
        -0.37466539161508,
        0.0,
        0.009292364626914438,
        0.01734179916995188,
        -0.07815848507355044,
        2.708438039338003,
        -1.1699552851247008,
        0.3146982583862741,
        0.05,
        0.8717840599646951,
        0.6838548519106389,
    ];
    /// `condition`: `cond(J_x_qa) ≤ 500` at every IK point, above it between the key poses.
    pub const CONDITION_RRRS_G6P4: [f64; 16] = [
        2.0016698871067327,
        0.19977524916006975,
        -0.4294677070054149,
        -0.44859991400146665,
        0.052287226278911775,
        0.9618774914570878,
        0.10607633083160338,
        0.08509602073645894,
        -0.039347330058924455,
        0.004702507658966768,
        2.561617253187577,
        1.0679775790622141,
        0.19543539940671437,
        0.23246627955573188,
        0.3710744163528072,
        0.8302603789459415,
    ];
    /// `design_self_collision`.
    pub const DESIGN_SELF_COLLISION_RUS_G6P4: [f64; 13] = [
        1.9757993579089097,
        -0.21956838643788876,
        -0.9351595826940695,
        0.7854941081087211,
        0.0489746835619054,
        -0.06654642231083344,
        0.028377350251929556,
        2.817517187225691,
        -1.8795084304357157,
        0.2557293014133021,
        0.14151398498943948,
        0.5845591038015673,
        0.8610341630762729,
    ];
    /// `traj_installation_space`.
    pub const TRAJ_INSTALLATION_SPACE_RUS_G6P4: [f64; 13] = [
        1.6948555595691466,
        0.21183664368314914,
        0.9373214354395811,
        0.3280290407722903,
        1.376547345315193,
        -0.04741043544419066,
        0.055539280393190144,
        2.66071879464094,
        1.8329329050785417,
        0.3207107303954253,
        0.12694658771225772,
        0.4460622720715829,
        1.0495676741930782,
    ];
    /// `param_platform_size`.
    pub const PARAM_PLATFORM_SIZE_RUS_G6P4: [f64; 13] = [
        2.2056762957753198,
        -0.17787598165144608,
        0.6633542206279273,
        0.09921342443148828,
        1.1943244745060075,
        -0.03513909041968753,
        0.030723690262527074,
        2.146674020517523,
        1.9078739213436067,
        0.5669058397262816,
        0.2628900656949555,
        0.7463813953093698,
        1.1993349985690849,
    ];
    /// `design_yield_strength`.
    pub const DESIGN_YIELD_STRENGTH_RRRS_G6P4: [f64; 16] = [
        1.9358977360200096,
        -0.12930283063894132,
        0.40481830622032516,
        0.515419434710651,
        0.5576629254741222,
        0.10182900723774127,
        1.4574597632572377,
        0.024592816335728865,
        0.0029995306699941403,
        -0.016170577292799984,
        2.7386503107600224,
        -0.4230046270332097,
        0.4324357104732215,
        0.0733288623333241,
        0.5860139296004518,
        0.7994637132812981,
    ];
}

/// Committed valid particle `k` of `structure` (HRC task).
fn valid(structure: &str, k: usize) -> &'static [f64] {
    let set = VALID.iter().find(|s| s.structure == structure).expect("committed valid set");
    set.particles[k]
}

/// The HRC task changed by `edit`.
fn hrc_variant(edit: impl FnOnce(&mut TaskDefinition)) -> Task {
    let mut def = hrc_definition();
    edit(&mut def);
    Task::new(def).expect("consistent task variant")
}

/// Evaluates `p` and asserts that it ends in `stage` with `fval` inside the stage's band and the
/// penalty as every objective (docs/model.md §5.2, §5.7).
fn lands(structure: &str, task: Task, p: &[f64], stage: Stage) -> Evaluation {
    let model = Model::compile(structure, task, "variant").expect("admitted structure");
    let mut ws = Workspace::new(&model);
    let e = evaluate(&model, p, &mut ws);
    assert_eq!(e.stage, stage, "{structure}: fval {:e}", e.fval);
    assert!(stage.band().contains(e.fval), "{structure}: {stage} fval {:e} outside its band", e.fval);
    if !stage.is_valid() {
        let n = model.record().n_objectives();
        assert!(e.objectives[..n].iter().all(|&o| o == e.fval), "{structure}: objectives = penalty");
    }
    e
}

/// The physical value of `o` in `e` (HRC record: f1..f6 first).
fn physical(e: &Evaluation, o: Objective) -> f64 {
    e.physical[Objective::PAPER.iter().position(|x| *x == o).expect("paper objective")]
}

/// Replaces the trajectory by `K1 → K2` (m, deg).
fn two_pose_trajectory(def: &mut TaskDefinition, k1: [f64; 6], k2: [f64; 6], limits: TrajectoryLimits) {
    def.trajectory = Some(TrajectoryDefinition {
        limits,
        poses: vec![("K1".into(), pose_from_deg(&k1)), ("K2".into(), pose_from_deg(&k2))],
        sequence: vec!["K1".into(), "K2".into()],
    });
}

/// A sphere obstacle (m).
fn sphere(center: [f64; 3], radius: f64) -> Shape {
    Shape::Sphere(Sphere::new(Vector3::from(center), radius).expect("valid sphere"))
}

// ---- group 5: post-trajectory (codes 1–10) ----

#[test]
fn actuator_torque_with_a_hard_f5_limit() {
    let task = hrc_variant(|d| d.limits.actuator_torque = Some(Limit::hard(10.0)));
    let e = lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 1), Stage::ActuatorTorque);
    let tau = physical(&e, Objective::F5);
    assert!(tau > 10.0 && e.fval == Penalty::actuator_torque(tau).value(), "f5 = {tau} Nm");
}

#[test]
fn design_yield_strength_on_the_hrc_task() {
    let p = found::DESIGN_YIELD_STRENGTH_RRRS_G6P4;
    lands("6-RRRS:G6P4", Task::hrc(), &p, Stage::DesignYieldStrength);
}

#[test]
fn material_stress_without_design_optimization() {
    let task = hrc_variant(|d| {
        d.limits.material_stress = Limit::hard(1e-3);
        d.options.design_optimization = false;
    });
    let e = lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 0), Stage::MaterialStress);
    assert!(e.link_section.iter().all(|v| v.is_nan()), "no design search");
}

#[test]
fn design_self_collision_on_the_hrc_task() {
    let p = found::DESIGN_SELF_COLLISION_RUS_G6P4;
    lands("6-RUS:G6P4", Task::hrc(), &p, Stage::DesignSelfCollision);
}

/// Gravity near the `f64` limit: the default section's dynamics still give a (non-finite) stress
/// that triggers the design search, whose re-evaluated stresses are NaN. Much larger values fail
/// as `numeric_error` before, smaller ones give `design_yield_strength`.
#[test]
fn design_error_when_the_design_dynamics_overflow() {
    let task = hrc_variant(|d| d.gravity = Vector3::new(0.0, 0.0, -1.9e307));
    let e = lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 1), Stage::DesignError);
    assert_eq!(e.fval, 9.9e5);
}

#[test]
fn detection_torque_with_a_hard_f1_limit() {
    let task = hrc_variant(|d| d.limits.detection_torque = Some(Limit::hard(1000.0)));
    let e = lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 0), Stage::DetectionTorque);
    let f1 = physical(&e, Objective::F1);
    assert!(f1 < 1000.0 && e.fval == Penalty::detection_torque(f1).value(), "f1 = {f1} Nm");
}

#[test]
fn clamping_angle_with_a_hard_f2_limit() {
    let task = hrc_variant(|d| d.limits.clamping_angle = Some(Limit::hard(179f64.to_radians())));
    let e = lands("6-RRRS:G6P4", task, valid("6-RRRS:G6P4", 0), Stage::ClampingAngle);
    let f2 = physical(&e, Objective::F2);
    assert!(f2 < 179f64.to_radians() && e.fval == Penalty::clamping_angle(f2).value(), "f2 = {f2} rad");
}

#[test]
fn clamping_distance_with_a_hard_f3_limit() {
    let task = hrc_variant(|d| d.limits.clamping_distance = Some(Limit::hard(1.0)));
    let e = lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 0), Stage::ClampingDistance);
    let f3 = physical(&e, Objective::F3);
    assert!(f3 < 1.0 && e.fval == Penalty::clamping_distance(f3).value(), "f3 = {f3} m");
}

/// With the condition limit switched to soft, a 1 mm position-error limit holds at every IK point
/// of the chosen mode (max 258 µm) but not between the key poses (above 10 mm there).
#[test]
fn position_error_on_the_trajectory_only() {
    let task = hrc_variant(|d| {
        d.limits.condition = Some(Limit::soft(500.0));
        d.limits.position_error = Some(Limit::hard(1e-3));
    });
    lands("6-RRRS:G6P4", task, &found::CONDITION_RRRS_G6P4, Stage::PositionError);
}

#[test]
fn condition_on_the_trajectory_only() {
    let e = lands("6-RRRS:G6P4", Task::hrc(), &found::CONDITION_RRRS_G6P4, Stage::Condition);
    assert!(e.fval > Penalty::condition(500.0).value(), "cond above the HRC limit of 500");
}

// ---- group 4: trajectory (codes 11–22) ----

/// A 1 cm sphere halfway between P2 and A4 is hit by the platform on the way, but not at any IK
/// point.
#[test]
fn traj_obstacle_between_key_poses() {
    let task = hrc_variant(|d| d.obstacles.push(sphere([0.075, 0.15, 0.95], 0.01)));
    lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 0), Stage::TrajObstacle);
}

#[test]
fn traj_installation_space_on_the_hrc_task() {
    lands("6-RUS:G6P4", Task::hrc(), &found::TRAJ_INSTALLATION_SPACE_RUS_G6P4, Stage::TrajInstallationSpace);
}

/// The HRC trajectory without reference points (IK points = the six key poses) and 76.2 mm
/// link capsules: two legs touch between key poses only (collision-free up to 75.7 mm at the key
/// poses, colliding there from 76.9 mm on).
#[test]
fn traj_self_collision_between_key_poses() {
    let task = hrc_variant(|d| {
        d.reference_points.clear();
        d.options.collision_diameter = 0.0762;
    });
    lands("6-RRUU:G3P3", task, valid("6-RRUU:G3P3", 0), Stage::TrajSelfCollision);
}

/// Reference points replaced by a straight horizontal pass `K1 → K2` through the workspace axis at
/// z = 1.1 m (IK points = K1, K2).
fn axis_pass(def: &mut TaskDefinition, k1: [f64; 2], k2: [f64; 2]) {
    def.reference_points.clear();
    let pose = |k: [f64; 2]| [k[0], k[1], 1.1, 0.0, 0.0, 0.0];
    two_pose_trajectory(def, pose(k1), pose(k2), TrajectoryLimits::HRC);
}

/// A pass along y: one actuated joint peaks halfway, so its span on the trajectory (max − min)
/// exceeds the span at K1, K2; the actuated span limit of 0.1888 rad lies between the two (window
/// 0.1820–0.1959 rad).
#[test]
fn traj_joint_range_with_a_midway_peak() {
    let task = hrc_variant(|d| {
        axis_pass(d, [0.0, -0.1], [0.0, 0.1]);
        d.limits.joint_span.actuated = 0.1888;
    });
    let e = lands("6-RRUU:G3P3", task, valid("6-RRUU:G3P3", 0), Stage::TrajJointRange);
    // The largest span is just below 0.196 rad: the value is that of a span ratio ≤ 0.196/0.1888.
    assert!(e.fval <= Penalty::traj_joint_range(0.196 / 0.1888).value(), "{:e}", e.fval);
}

/// A pass along x: `cond(Φ_q,i)` of one leg peaks halfway; a leg-singularity limit of 8.716 holds
/// at K1, K2 and fails between them (window 8.701–8.732).
#[test]
fn traj_ik_singularity_with_a_midway_peak() {
    let task = hrc_variant(|d| {
        axis_pass(d, [-0.2, 0.0], [0.2, 0.0]);
        d.limits.leg_singularity = 8.716;
    });
    let e = lands("6-RRUU:G3P3", task, valid("6-RRUU:G3P3", 0), Stage::TrajIkSingularity);
    assert_eq!(e.fval, 5e8);
}

/// The HRC reference points with a trajectory between key poses 1 nm apart: no joint moves by
/// 1e-8 rad.
#[test]
fn traj_inactive_joint_on_a_standstill_trajectory() {
    let task = hrc_variant(|d| {
        let k1 = [-0.15, 0.2, 0.9, 0.0, 0.0, 0.0];
        let k2 = [-0.15 + 1e-9, 0.2, 0.9, 0.0, 0.0, 0.0];
        two_pose_trajectory(d, k1, k2, TrajectoryLimits::HRC);
    });
    let e = lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 0), Stage::TrajInactiveJoint);
    assert_eq!(e.fval, 1e8);
}

/// An actuation-singularity limit of 1000 (no task-file key; default 1e12): `cond(J_qa_x)` stays
/// below it at every IK point (max 118) and exceeds it between the key poses.
#[test]
fn traj_actuation_singularity_below_the_actuation_limit() {
    let task = hrc_variant(|d| d.limits.actuation_singularity = 1000.0);
    lands("6-RRRS:G6P4", task, &found::CONDITION_RRRS_G6P4, Stage::TrajActuationSingularity);
}

/// Two key poses without reference points and one IK step between them (50 ms sampling, limits
/// that make the segment shorter than a sample): the warm-started Newton cannot bridge K1 → K2,
/// both of which are reachable.
#[test]
fn traj_ik_failed_on_a_single_step_trajectory() {
    let task = hrc_variant(|d| {
        let k1 = [
            0.11725317088573062,
            0.10039514010913297,
            1.0524248278096164,
            -14.785998525581356,
            13.591093486284926,
            -20.871200202821534,
        ];
        let k2 = [
            0.2019142323928907,
            -0.06543121597419532,
            1.0819667320181958,
            -19.744150330915588,
            4.232616266756608,
            2.470502279677323,
        ];
        let fast = TrajectoryLimits { v_max: 100.0, a_max: 1e4, jerk_time: 0.01, ts: 0.05 };
        d.reference_points.clear();
        two_pose_trajectory(d, k1, k2, fast);
    });
    assert_eq!(task.trajectory().expect("trajectory").len(), 2, "K1 and K2 only");
    let e = lands("6-RRUU:G3P3", task, valid("6-RRUU:G3P3", 0), Stage::TrajIkFailed);
    assert_eq!(e.fval, Penalty::traj_ik_failed(1, 2).value(), "fails at sample 1");
}

// ---- group 3: reference points (codes 23–35) ----

/// A 2 cm sphere at R1, inside the platform sphere there.
#[test]
fn ref_obstacle_at_a_reference_point() {
    let task = hrc_variant(|d| d.obstacles.push(sphere([0.0, 0.0, 0.85], 0.02)));
    lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 0), Stage::RefObstacle);
}

#[test]
fn ref_installation_space_on_the_hrc_task() {
    lands("6-RRRS:G6P4", Task::hrc(), &found::REF_INSTALLATION_SPACE_RRRS_G6P4, Stage::RefInstallationSpace);
}

#[test]
fn ref_self_collision_on_the_hrc_task() {
    lands("6-RUS:G6P4", Task::hrc(), &found::REF_SELF_COLLISION_RUS_G6P4, Stage::RefSelfCollision);
}

/// `elbow_in`: the particle's only valid mode has outward elbows, every inward mode fails earlier
/// or mismatches.
#[test]
fn ref_assembly_mode_with_an_elbow_filter() {
    let task = hrc_variant(|d| d.options.assembly = AssemblyFilter::ElbowIn);
    lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 0), Stage::RefAssemblyMode);
}

#[test]
fn ref_position_error_on_the_hrc_task() {
    lands("6-RRRS:G6P4", Task::hrc(), &found::REF_POSITION_ERROR_RRRS_G6P4, Stage::RefPositionError);
}

#[test]
fn ref_condition_on_the_hrc_task() {
    lands("6-RURU:G5P5", Task::hrc(), &found::REF_CONDITION_RURU_G5P5, Stage::RefCondition);
}

#[test]
fn ref_actuation_singularity_on_the_hrc_task() {
    let p = found::REF_ACTUATION_SINGULARITY_RURU_G5P5;
    lands("6-RURU:G5P5", Task::hrc(), &p, Stage::RefActuationSingularity);
}

/// A leg-singularity limit of 5: `cond(Φ_q,i) ≥ 1` and the valid particle's legs exceed 5 at
/// some IK points.
#[test]
fn ref_leg_singularity_with_a_tight_limit() {
    let task = hrc_variant(|d| d.limits.leg_singularity = 5.0);
    lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 1), Stage::RefLegSingularity);
}

#[test]
fn ref_ik_failed_on_the_hrc_task() {
    let e = lands("6-RURU:G3P3", Task::hrc(), &found::REF_IK_FAILED_RURU_G3P3, Stage::RefIkFailed);
    assert!(e.assembly_mode.is_none(), "no mode was formed");
}

/// Without a crank (`a2 = d2 = 0`) the actuated axis and the universal joint intersect at `A_i`:
/// every leg Jacobian `Φ_q,i` is singular (rotation about the rod), so the IK fails singular.
#[test]
fn ref_ik_all_singular_without_a_crank() {
    let structure = "6-RUS:G6P4";
    let model = Model::compile(structure, Task::hrc(), "hrc").expect("model");
    let at = |name: &str| model.layout().index_of(name).expect("parameter");
    let mut p = valid(structure, 1).to_vec();
    (p[at("leg_a2")], p[at("leg_d2")], p[at("leg_a4")]) = (0.0, 0.0, 1.0);
    let e = lands(structure, Task::hrc(), &p, Stage::RefIkAllSingular);
    assert_eq!(e.fval, 9.9e10);
}

#[test]
fn ref_coupling_unreachable_on_the_hrc_task() {
    let p = found::REF_COUPLING_UNREACHABLE_RURU_G5P5;
    lands("6-RURU:G5P5", Task::hrc(), &p, Stage::RefCouplingUnreachable);
}

/// Base radius 0.95 m, platform radius 0.05 m, leg reach 0.45 m: ρ = (0.90 − 0.45)/0.45 = 1.
#[test]
fn ref_leg_too_short_for_the_radius_difference() {
    let structure = "6-RUS:G6P4";
    let model = Model::compile(structure, Task::hrc(), "hrc").expect("model");
    let at = |name: &str| model.layout().index_of(name).expect("parameter");
    let mut p = valid(structure, 1).to_vec();
    for (name, v) in [
        ("scale", 0.3),
        ("leg_a2", 0.5),
        ("leg_a4", 1.0),
        ("leg_d2", 0.0),
        ("leg_d4", 0.0),
        ("base_radius", 0.95),
        ("platform_radius", 0.05),
        ("base_pair_distance", 0.2),
        ("platform_pair_distance", 0.2),
    ] {
        p[at(name)] = v;
    }
    let e = lands(structure, Task::hrc(), &p, Stage::RefLegTooShort);
    assert!((e.fval - Penalty::ref_leg_too_short(1.0).value()).abs() < 1e-3 * e.fval, "{:e}", e.fval);
}

// ---- group 2: parameter checks (codes 36–44) ----

/// Base pair distance 3.4·r_b: the effective base radius 0.9·√(1 + 1.7²) exceeds 1.0 m.
#[test]
fn param_base_size_above_the_absolute_limit() {
    let structure = "6-RUS:G6P4";
    let model = Model::compile(structure, Task::hrc(), "hrc").expect("model");
    let mut p = valid(structure, 0).to_vec();
    p[model.layout().index_of("base_radius").expect("parameter")] = 0.9;
    p[model.layout().index_of("base_pair_distance").expect("parameter")] = 3.4;
    let e = lands(structure, Task::hrc(), &p, Stage::ParamBaseSize);
    let r_eff = 0.9 * (1.0 + 1.7f64.powi(2)).sqrt();
    assert!((e.fval - Penalty::param_base_size(r_eff - 1.0).value()).abs() < 1e-3 * e.fval);
}

#[test]
fn param_platform_size_on_the_hrc_task() {
    lands("6-RUS:G6P4", Task::hrc(), &found::PARAM_PLATFORM_SIZE_RUS_G6P4, Stage::ParamPlatformSize);
}

#[test]
fn param_chain_length_with_a_reach_limit() {
    let task = hrc_variant(|d| d.limits.max_chain_length = Some(0.1));
    lands("6-RRUU:G8P4", task, valid("6-RRUU:G8P4", 0), Stage::ParamChainLength);
}

#[test]
fn param_platform_base_ratio_with_a_ratio_limit() {
    let task = hrc_variant(|d| d.limits.max_platform_base_ratio = Some(0.01));
    lands("6-RURU:G3P3", task, valid("6-RURU:G3P3", 0), Stage::ParamPlatformBaseRatio);
}

// ---- code 46: numeric errors ----

/// Gravity of 1e308 m/s²: the default-section dynamics overflow (post-trajectory group, 1e7).
#[test]
fn numeric_error_in_the_post_trajectory_group() {
    let task = hrc_variant(|d| d.gravity = Vector3::new(0.0, 0.0, -1e308));
    let e = lands("6-RUS:G6P4", task, valid("6-RUS:G6P4", 1), Stage::NumericError);
    assert_eq!(e.fval, 1e7);
}

/// A reference point rolled by 90° about the world x axis, seen from a base rotated by 90° about z:
/// its Euler angles in frame 0 have `φ2 = ±90°` (reference-point group, 1e13).
#[test]
fn numeric_error_in_the_reference_point_group() {
    let structure = "6-RUS:G6P4";
    let task = hrc_variant(|d| d.reference_points.push(pose_from_deg(&[0.0, 0.0, 1.0, 90.0, 0.0, 0.0])));
    let model = Model::compile(structure, Task::hrc(), "hrc").expect("model");
    let mut p = valid(structure, 1).to_vec();
    p[model.layout().index_of("base_rot_z").expect("parameter")] = std::f64::consts::FRAC_PI_2;
    let e = lands(structure, task, &p, Stage::NumericError);
    assert_eq!(e.fval, 1e13);
}
