//! The fitness pipeline (docs/model.md §5.1): a pure function of (model, p) with early abort in band
//! order. Scratch lives in a per-thread [`Workspace`], allocated once per model and reset per
//! particle (docs/model.md §10.2 rule 1).
//!
//! Groups, each checked in descending band order:
//! 1. input (§1.7) → `invalid_input`;
//! 2. parameter checks, codes 44 … 36 (`parameters.rs`);
//! 3. reference points: the particle context in frame 0, pre-checks 35, 34, assembly modes (33, 32 for discovery failures), then
//!    per mode codes 33 … 23 (`reference.rs`);
//! 4. trajectory of every surviving mode in ascending index: monitored codes 22, 21, 20, 19, 14,
//!    then 18 … 15 and 13 … 11 (`trajectory.rs`);
//! 5. post-trajectory codes 10 … 1 and the objectives (`post_trajectory.rs`);
//! 6. mode selection (§5.5); the chosen mode's record (`output.rs`).
//!
//! Conventions where docs/model.md leaves room:
//! * A failure before any assembly mode exists (groups 1–2, codes 35 and 34, a failed discovery)
//!   ends the particle; every later failure ends only its mode, and a NaN or failed
//!   factorization inside a mode is that mode's `numeric_error` with the group's value.
//! * Physical values and raw constraints G are reported for the quantities reached in band
//!   order (`null` otherwise); `hierarchy` always. Soft f1–f3 and the objectives without a check
//!   are reached only by valid modes.
//! * G of the condition number, position error, joint range, self-collision, installation space
//!   and obstacles is the worst value over every configuration evaluated (IK points and
//!   trajectory samples); the `condition`, `positionerror` and `jointrange` objectives and the
//!   selection tie-breaker use the trajectory samples only.
//! * `material_stress` G is taken after §7: the chosen section's stress, `r_min·f_lim` if no
//!   section is strong enough, else (design off, or all feasible sections collide) the default
//!   section's stress.
//! * Without an interaction space f1–f3 are normalized 0 with physical `null` and G = −1, like f1
//!   without a qualifying contact point.
//! * Codes 41 (`param_base_tilt`), 40 (`param_min_joint_distance`) and 37
//!   (`param_conic_base_elevation`) need limits that no task can set, so they never apply.
//! * Points-only tasks: the IK points at rest are the samples; the trajectory-IK events
//!   (22, 21, 20, 19, 14) and the inactive-joint check (18) do not apply, joint spans (17) are
//!   max − min over the points, dynamics are static and f6 = 0.

use super::detail::{Detail, mode_detail};
use super::group_clock::{GroupClock, NoClock, StageGroup};
use super::model::Model;
use super::output::{mode_evaluation, particle_evaluation};
use super::parameters::parameter_checks;
use super::particle::{ModeRecord, ModeValues, Particle};
use super::result::Evaluation;
use super::selection::select_mode;
use super::stage::{NumericErrorGroup, Penalty};
use super::workspace::Workspace;
use super::{post_trajectory, reference, trajectory};
use crate::kinematics::assembly::AssemblyMode;

/// Evaluates the normalized parameter vector `p` (docs/model.md §5): the chosen assembly mode's stage,
/// penalty or aggregate, objectives, physical values and raw constraints. Deterministic in
/// `(model, p)`; `ws` should come from [`Workspace::new`] for `model` (another model's workspace
/// is rebuilt, which allocates) and is reset here. No heap allocation.
pub fn evaluate(model: &Model, p: &[f64], ws: &mut Workspace) -> Evaluation {
    evaluate_with(model, p, ws, &mut NoClock)
}

/// [`evaluate`], telling `clock` where each stage group begins and when the particle ends
/// (docs/model.md §5.1; [`GroupClock`]). The same operations as [`evaluate`]: the clock only
/// observes.
pub fn evaluate_with(
    model: &Model,
    p: &[f64],
    ws: &mut Workspace,
    clock: &mut impl GroupClock,
) -> Evaluation {
    let evaluation = run(model, p, ws, clock).0;
    clock.end();
    evaluation
}

/// [`evaluate`] plus the per-sample detail of the chosen mode (docs/model.md §5.7, docs/interfaces.md §3
/// `--detail`): time, end-effector pose vector `x` in frame 0, joint angles and actuator torques.
/// The chosen mode's trajectory is recomputed (allocates the detail).
pub fn evaluate_detail(model: &Model, p: &[f64], ws: &mut Workspace) -> (Evaluation, Detail) {
    let (evaluation, particle) = run(model, p, ws, &mut NoClock);
    let detail = match (particle, evaluation.assembly_mode) {
        (Some(particle), Some(index)) => {
            let mode = ws.assembly.modes().iter().find(|m| m.index == usize::from(index)).copied();
            let record = ws.modes.iter().find(|r| r.index == index).copied();
            match (mode, record) {
                (Some(mode), Some(record)) => mode_detail(&particle, ws, &mode, &record),
                _ => Detail::default(),
            }
        }
        _ => Detail::default(),
    };
    (evaluation, detail)
}

/// The pipeline; also returns the particle context for [`evaluate_detail`] when modes exist.
fn run<'a>(
    model: &'a Model,
    p: &[f64],
    ws: &mut Workspace,
    clock: &mut impl GroupClock,
) -> (Evaluation, Option<Particle<'a>>) {
    clock.begin(StageGroup::ParameterChecks);
    if !ws.fits(model) {
        // A workspace of another model (a caller error): rebuild it rather than misindex.
        *ws = Workspace::new(model);
    }
    ws.reset();
    let Ok(desc) = model.layout().to_robot(p) else {
        return (particle_evaluation(model, Penalty::invalid_input()), None);
    };
    if let Some(penalty) = parameter_checks(model, &desc) {
        return (particle_evaluation(model, penalty), None);
    }
    clock.begin(StageGroup::ReferencePoints);
    let particle = match reference::particle(model, desc, p, ws) {
        Ok(pt) => pt,
        Err(penalty) => return (particle_evaluation(model, penalty), None),
    };
    if let Err(penalty) = reference::particle_checks(&particle, ws) {
        return (particle_evaluation(model, penalty), None);
    }
    for m in 0..ws.assembly.modes().len() {
        let mode = ws.assembly.modes()[m];
        let rec = evaluate_mode(&particle, ws, &mode, clock);
        ws.summaries.push(rec.summary(model.task()));
        ws.modes.push(rec);
    }
    let task = model.task();
    let Some(chosen) = select_mode(&ws.summaries, task.options().mode_selection, task.objectives()) else {
        let penalty = Penalty::numeric_error(NumericErrorGroup::ReferencePoints);
        return (particle_evaluation(model, penalty), None);
    };
    // `ws.modes[m]` is the record of `ws.assembly.modes()[m]`.
    let evaluation = mode_evaluation(model, &ws.modes[chosen], ws.assembly.modes()[chosen].elbow_signs);
    (evaluation, Some(particle))
}

/// One mode through groups 3–5 (docs/model.md §5.1); the first violation ends it.
fn evaluate_mode(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    mode: &AssemblyMode,
    clock: &mut impl GroupClock,
) -> ModeRecord {
    let mut values = ModeValues::new();
    clock.begin(StageGroup::ReferencePoints);
    let outcome = reference::mode_checks(pt, ws, mode, &mut values)
        .and_then(|()| {
            clock.begin(StageGroup::Trajectory);
            trajectory::mode_trajectory(pt, ws, mode, &mut values)
        })
        .and_then(|()| {
            clock.begin(StageGroup::Post);
            post_trajectory::post_trajectory(pt, ws, mode, &mut values, clock)
        });
    let penalty = match outcome {
        Ok(aggregate) => Penalty::valid(aggregate),
        Err(penalty) => penalty,
    };
    ModeRecord { index: mode.index as u8, penalty, values }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::dynamics::TubeSection;
    use crate::evaluation::stage::Stage;
    use crate::evaluation::testing::{
        VALID, biased_particle, check_invariants, custom_model, evaluate_fresh, hrc_model, record_bits,
        uniform_particle,
    };
    use crate::math::SplitMix64;
    use crate::task::{Constraint, Limit, Objective, Task, TaskDefinition};

    #[test]
    fn random_particles_never_panic_and_stay_in_band() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let mut rng = SplitMix64::new(2024);
        let mut stages = std::collections::BTreeSet::new();
        for n in 0..240 {
            let p = if n % 3 == 0 { biased_particle(&mut rng) } else { uniform_particle(&model, &mut rng) };
            let e = evaluate(&model, &p, &mut ws);
            check_invariants(&model, &e);
            stages.insert(e.stage);
        }
        // The sample reaches several groups: parameter checks, reference points, trajectory.
        assert!(stages.iter().any(|s| s.code() >= 36 && s.code() <= 44), "{stages:?}");
        assert!(stages.iter().any(|s| (23..=35).contains(&s.code())), "{stages:?}");
    }

    #[test]
    fn every_chain_and_coupling_family_evaluates() {
        let structures =
            ["6-RRRS:G1P1", "6-RURU:G5P2", "6-RUUR:G4P8", "6-RRUU:G8P5", "6-RUS:G6P4:mirror", "6-RUUR:G9P3"];
        let mut rng = SplitMix64::new(17);
        for name in structures {
            let model = Model::compile(name, Task::hrc(), "hrc").unwrap_or_else(|e| panic!("{name}: {e}"));
            let mut ws = Workspace::new(&model);
            for _ in 0..40 {
                let p = uniform_particle(&model, &mut rng);
                let e = evaluate(&model, &p, &mut ws);
                check_invariants(&model, &e);
                let again = evaluate(&model, &p, &mut ws);
                assert_eq!(record_bits(&model, &e), record_bits(&model, &again), "{name}");
            }
        }
    }

    #[test]
    fn valid_particles_of_the_hrc_task() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let record = model.record();
        for p in VALID {
            let e = evaluate(&model, &p, &mut ws);
            assert_eq!(e.stage, Stage::Valid, "{p:?}: {} {:e}", e.stage, e.fval);
            check_invariants(&model, &e);
            // The aggregate is the mean of f1..f6 (equal weights).
            let mean = e.objectives[..6].iter().sum::<f64>() / 6.0;
            assert!((e.fval - mean).abs() < 1e-9 * mean);
            let phys = |o: Objective| e.physical[record.objectives.iter().position(|x| *x == o).unwrap()];
            // Soft HRC limits are reported, hard ones hold: cond < 500, position error < 500 µm.
            let g = |c: Constraint| e.constraints[record.constraint_index(c).unwrap()];
            assert!(g(Constraint::Condition) < 0.0 && g(Constraint::PositionError) < 0.0);
            assert!(g(Constraint::MaterialStress) < 0.0);
            assert!(phys(Objective::F1) > 0.0 && phys(Objective::F5) > 0.0 && phys(Objective::F4) > 2.0);
            assert!(phys(Objective::F6) > 0.0 && phys(Objective::F6) < 8.0);
            assert!((0.0..=PI).contains(&phys(Objective::F2)));
            // f1 is normalized from its physical value.
            let f1 = phys(Objective::F1);
            assert!((e.objectives[0] - crate::evaluation::normalize(Objective::F1, f1)).abs() < 1e-12);
            assert!(e.link_section.iter().all(|v| v.is_nan()), "default section suffices");
            // The elbow signs are those of the chosen mode of the assembly-mode search.
            let index = usize::from(e.assembly_mode.unwrap());
            let mode = ws.assembly.mode(index).expect("the chosen mode exists");
            assert_eq!(e.elbow_signs, Some(mode.elbow_signs));
        }
    }

    #[test]
    fn determinism_with_a_reused_workspace() {
        let model = hrc_model();
        let mut rng = SplitMix64::new(99);
        let mut particles: Vec<Vec<f64>> = VALID.iter().map(|p| p.to_vec()).collect();
        for n in 0..24 {
            particles.push(if n % 2 == 0 {
                biased_particle(&mut rng)
            } else {
                uniform_particle(&model, &mut rng)
            });
        }
        let mut ws = Workspace::new(&model);
        let first: Vec<Vec<u64>> =
            particles.iter().map(|p| record_bits(&model, &evaluate(&model, p, &mut ws))).collect();
        // Reverse order with the same workspace, and each particle twice in a row.
        for (k, p) in particles.iter().enumerate().rev() {
            assert_eq!(record_bits(&model, &evaluate(&model, p, &mut ws)), first[k], "particle {k}");
            assert_eq!(record_bits(&model, &evaluate(&model, p, &mut ws)), first[k], "particle {k}");
        }
        // A fresh workspace gives the same records.
        let mut fresh = Workspace::new(&model);
        assert_eq!(record_bits(&model, &evaluate(&model, &particles[1], &mut fresh)), first[1]);
    }

    #[test]
    fn invalid_input() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let p = VALID[0];
        let mut cases: Vec<Vec<f64>> = vec![p[..12].to_vec(), [p.as_slice(), &[0.0]].concat(), vec![]];
        for (k, bad) in [(0, f64::NAN), (3, f64::INFINITY), (7, 3.2), (9, 0.05), (11, -1.0)] {
            let mut q = p.to_vec();
            q[k] = bad;
            cases.push(q);
        }
        for q in &cases {
            let e = evaluate(&model, q, &mut ws);
            assert_eq!((e.stage, e.fval, e.assembly_mode), (Stage::InvalidInput, 1e14, None), "{q:?}");
            check_invariants(&model, &e);
            let h = model.record().constraint_index(Constraint::Hierarchy).unwrap();
            assert_eq!(e.constraints[h], 12.0);
            assert!(e.physical.iter().all(|v| v.is_nan()));
        }
        // Excursions up to 1e-9 of the range are clamped, not rejected.
        let mut q = p.to_vec();
        q[7] = 3.1 + 1e-10;
        assert_ne!(evaluate(&model, &q, &mut ws).stage, Stage::InvalidInput);
    }

    #[test]
    fn parameter_checks_in_band_order() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        // Platform pair distance 3.4: r_p,eff = 0.29·√(1 + 1.7²) = 0.572 > 0.30 (code 39) and base
        // pair distance 3.4: r_b,eff = 0.9·1.97 > 1.0 (code 38): the platform check comes first.
        let mut p = VALID[0];
        (p[9], p[10], p[11], p[12]) = (0.9, 0.29, 3.4, 3.4);
        let e = evaluate(&model, &p, &mut ws);
        assert_eq!(e.stage, Stage::ParamPlatformSize);
        let r_eff = 0.29 * (1.0 + 1.7f64.powi(2)).sqrt();
        assert!((e.fval - Penalty::param_platform_size(r_eff / 0.3 - 1.0).value()).abs() < 1.0);
        p[12] = 0.2;
        assert_eq!(evaluate(&model, &p, &mut ws).stage, Stage::ParamBaseSize);
        // A limit on the chain length (code 42) outranks both.
        let limited = custom_model(|d| d.limits.max_chain_length = Some(0.5));
        assert_eq!(evaluate_fresh(&limited, &p).stage, Stage::ParamChainLength);
        // Legs far too short for the base height: ref_coupling_unreachable, before any IK.
        let mut short = VALID[0];
        (short[1], short[2]) = (0.05, 0.2);
        let e = evaluate(&model, &short, &mut ws);
        assert_eq!(e.stage, Stage::RefCouplingUnreachable);
        assert!(e.assembly_mode.is_none());
    }

    #[test]
    fn mirror_and_conic_parameter_checks() {
        // Mirrored legs without d-parameters: the mirror has no effect (code 44).
        let mirror = Model::compile("6-RUS:G6P4:mirror", Task::hrc(), "hrc").unwrap();
        let mut ws = Workspace::new(&mirror);
        let mut p = VALID[0];
        (p[5], p[6]) = (0.0, 0.0);
        let e = evaluate(&mirror, &p, &mut ws);
        assert_eq!((e.stage, e.fval), (Stage::ParamMirrorRatio, Penalty::param_mirror_ratio(0.0).value()));
        // Conic base elevation within 5° of 90° (code 36).
        let conic = Model::compile("6-RUUR:G4P8", Task::hrc(), "hrc").unwrap();
        let mut ws = Workspace::new(&conic);
        let mut rng = SplitMix64::new(3);
        let k = conic.layout().index_of("base_elevation").unwrap();
        let mut hits = 0;
        for _ in 0..20 {
            let mut p = uniform_particle(&conic, &mut rng);
            p[k] = 88f64.to_radians();
            let e = evaluate(&conic, &p, &mut ws);
            // Size checks (38, 39) rank above and may decide first.
            if !matches!(e.stage, Stage::ParamBaseSize | Stage::ParamPlatformSize) {
                assert_eq!(e.stage, Stage::ParamConicBaseNearAxis);
                assert!((e.fval - Penalty::param_conic_base_near_axis(p[k]).value()).abs() < 1.0);
                hits += 1;
            }
        }
        assert!(hits > 0);
    }

    #[test]
    fn trajectory_checks_follow_their_limits() {
        let p = VALID[0];
        type Edit = fn(&mut TaskDefinition);
        let cases: [(Edit, Stage); 5] = [
            (|d| d.limits.joint_velocity.passive = 0.05, Stage::TrajJointVelocity),
            (|d| d.limits.joint_acceleration.actuated = 0.5, Stage::TrajJointAcceleration),
            (|d| d.limits.configuration_jump = 1e-12, Stage::TrajConfigurationJump),
            (|d| d.limits.leg_singularity_traj = 1.5, Stage::TrajLegSingularity),
            (|d| d.limits.joint_span.universal = 0.01, Stage::RefJointRange),
        ];
        let n = Task::hrc().trajectory().unwrap().len();
        for (edit, expected) in cases {
            let model = custom_model(edit);
            let e = evaluate_fresh(&model, &p);
            assert_eq!(e.stage, expected, "{:e}", e.fval);
            check_invariants(&model, &e);
            if expected == Stage::TrajConfigurationJump {
                // The first step already jumps against the tiny limit: FR = 1 − 1/N_t.
                assert_eq!(e.fval, Penalty::traj_configuration_jump(1, n).value());
            }
            if expected == Stage::TrajLegSingularity {
                assert_eq!(e.fval, Penalty::traj_leg_singularity(0, n).value());
            }
        }
        // Without the self-collision check the record has no self_collision value.
        let model = custom_model(|d| d.options.self_collision = false);
        assert!(model.record().constraint_index(Constraint::SelfCollision).is_none());
        assert_eq!(evaluate_fresh(&model, &p).stage, Stage::Valid);
    }

    #[test]
    fn hard_limits_and_design_optimization() {
        // Tighter hard condition limit: the valid particle fails in group 3 or 5 with `condition`.
        let p = VALID[0];
        let base = hrc_model();
        let valid = evaluate_fresh(&base, &p);
        let tight = custom_model(|d| d.limits.condition = Some(Limit::hard(5.0)));
        let e = evaluate_fresh(&tight, &p);
        assert!(matches!(e.stage, Stage::Condition | Stage::RefCondition), "{}", e.stage);
        check_invariants(&tight, &e);
        // A material-stress limit below the default section's stress: design optimization on →
        // a thicker section with f_ms at or below the limit; off → material_stress.
        let f_lim = 0.05;
        let design = custom_model(|d| d.limits.material_stress = Limit::hard(f_lim));
        let e = evaluate_fresh(&design, &p);
        let record = design.record();
        let g = |e: &Evaluation, c: Constraint| e.constraints[record.constraint_index(c).unwrap()];
        assert_eq!(e.stage, Stage::Valid, "{} {:e}", e.stage, e.fval);
        check_invariants(&design, &e);
        let [d, wall] = e.link_section;
        assert!(d > TubeSection::DEFAULT.outer_diameter && d <= 0.080 + 1e-12, "{d}");
        assert!(wall >= TubeSection::DEFAULT.wall_thickness && wall <= d / 2.0);
        let stress = g(&e, Constraint::MaterialStress);
        assert!(stress <= 0.0 && stress > -0.2, "the lightest feasible section is near the limit: {stress}");
        // Heavier links than the default section: larger effective mass f4.
        assert!(e.physical[3] > valid.physical[3], "f4 {} vs {}", e.physical[3], valid.physical[3]);
        // Without the limit the same particle keeps the default section (NaN extras).
        assert!(valid.link_section.iter().all(|v| v.is_nan()));
        let off = custom_model(|d| {
            d.limits.material_stress = Limit::hard(f_lim);
            d.options.design_optimization = false;
        });
        let e = evaluate_fresh(&off, &p);
        assert_eq!(e.stage, Stage::MaterialStress);
        assert!(g(&e, Constraint::MaterialStress) > 0.0);
        assert!(e.constraints[record.constraint_index(Constraint::ActuatorTorque).unwrap()].is_nan());
    }

    #[test]
    fn objective_options_and_reference_objectives() {
        let p = VALID[1];
        let model = hrc_model();
        let sampled = evaluate_fresh(&model, &p);
        let f1 = |e: &Evaluation| e.physical[0];
        // Exact f1 is the true minimum over the directions: at most the sampled value.
        let exact = custom_model(|d| d.objectives.f1_mode = crate::task::F1Mode::Exact);
        let e = evaluate_fresh(&exact, &p);
        assert!(f1(&e) <= f1(&sampled) && f1(&e) > 0.0, "{} vs {}", f1(&e), f1(&sampled));
        // Only the last segments: fewer contact points, a larger (or equal) minimum.
        let last = custom_model(|d| d.objectives.f1_segments = crate::task::F1Segments::Last);
        assert!(f1(&evaluate_fresh(&last, &p)) >= f1(&sampled));
        // Every objective enabled: the aggregate is their mean, all physical values are finite.
        let all = custom_model(|d| {
            d.objectives = crate::task::ObjectiveSettings::with_equal_weights(Objective::ALL.to_vec())
        });
        let e = evaluate_fresh(&all, &p);
        assert_eq!(e.stage, Stage::Valid);
        assert_eq!(all.record().n_objectives(), 14);
        let mean = e.objectives[..14].iter().sum::<f64>() / 14.0;
        assert!((e.fval - mean).abs() < 1e-9 * mean);
        assert!(e.physical[..14].iter().all(|v| v.is_finite()), "{:?}", e.physical);
        // Shared objectives are unchanged by enabling more.
        assert_eq!(
            record_bits(&model, &sampled)[4..10],
            {
                let mut b = record_bits(&all, &e);
                b.drain(4..10).collect::<Vec<_>>()
            }[..]
        );
        // Mass: 6 legs of two tubes plus platform and payload; power = 6·τ_max·q̇_max.
        let (mass, power) = (e.physical[6], e.physical[13]);
        assert!(mass > 2.0 && mass < 20.0, "{mass}");
        assert!((power - 6.0 * e.physical[4] * e.physical[5]).abs() < 1e-9 * power);
        // Without an interaction space f1..f3 are 0 (physical null, G = −1 where limited).
        let blind = custom_model(|d| d.interaction_space = None);
        let e = evaluate_fresh(&blind, &p);
        assert_eq!(e.stage, Stage::Valid);
        assert_eq!(&e.objectives[..3], &[0.0; 3]);
        assert!(e.physical[..3].iter().all(|v| v.is_nan()));
        let g = |c: Constraint| e.constraints[blind.record().constraint_index(c).unwrap()];
        assert_eq!(
            [g(Constraint::DetectionTorque), g(Constraint::ClampingAngle), g(Constraint::ClampingDistance)],
            [-1.0; 3]
        );
    }

    #[test]
    fn detail_of_the_chosen_mode() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let (e, detail) = evaluate_detail(&model, &VALID[1], &mut ws);
        assert_eq!(record_bits(&model, &e), record_bits(&model, &evaluate(&model, &VALID[1], &mut ws)));
        let n = model.task().trajectory().unwrap().len();
        assert_eq!(detail.samples.len(), n);
        let f5 = e.physical[4];
        let mut tau_max = 0.0_f64;
        for (k, s) in detail.samples.iter().enumerate() {
            assert!((s.t - k as f64 * 0.01).abs() < 1e-9);
            assert!(s.x.iter().chain(s.q.iter().flatten()).chain(&s.tau).all(|v| v.is_finite()));
            tau_max = s.tau.iter().fold(tau_max, |m, t| m.max(t.abs()));
        }
        // The detail torques are those of f5; E sits 0.9 m below P1's base-frame height.
        assert!((tau_max - f5).abs() <= 1e-12 * f5, "{tau_max} vs {f5}");
        let base_z = VALID[1][7];
        assert!((detail.samples[0].x[2] - (base_z - 0.9)).abs() < 1e-12, "ceiling base: z_0 points down");
        // An early abort has no detail.
        let (e, detail) = evaluate_detail(&model, &[0.5; 13], &mut ws);
        assert!(!e.stage.is_valid() && detail.samples.is_empty());
    }

    #[test]
    fn points_only_task_is_static() {
        let model = custom_model(|d| d.trajectory = None);
        let e = evaluate_fresh(&model, &VALID[0]);
        check_invariants(&model, &e);
        assert_eq!(e.stage, Stage::Valid, "{} {:e}", e.stage, e.fval);
        // f6 = 0 (at rest); joint velocities and accelerations vanish.
        assert_eq!(e.physical[5], 0.0);
        let g = |c: Constraint| e.constraints[model.record().constraint_index(c).unwrap()];
        assert_eq!((g(Constraint::JointVelocity), g(Constraint::JointAcceleration)), (-1.0, -1.0));
        let (_, detail) = evaluate_detail(&model, &VALID[0], &mut Workspace::new(&model));
        assert_eq!(detail.samples.len(), model.task().ik_points().len());
        assert!(detail.samples.iter().all(|s| s.t.is_nan() && s.tau.iter().all(|t| t.is_finite())));
    }
}
