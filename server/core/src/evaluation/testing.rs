//! Test data of the evaluation unit tests, in one place: the HRC models, two valid `6-RUS:G6P4`
//! particles, random particles and the invariants every evaluation satisfies.

use std::f64::consts::PI;

use super::model::Model;
use super::parameters::parameter_checks;
use super::particle::{ModeValues, Particle};
use super::reference::{mode_checks, particle, particle_checks};
use super::result::Evaluation;
use super::trajectory::mode_trajectory;
use super::workspace::Workspace;
use crate::fixtures::valid::{VALID_6_RUS_G6P4, VALID_6_RUS_G6P4_SECOND};
use crate::kinematics::assembly::AssemblyMode;
use crate::math::SplitMix64;
use crate::task::hrc::hrc_definition;
use crate::task::{Constraint, Task, TaskDefinition};

pub(crate) fn hrc_model() -> Model {
    Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").expect("model")
}

pub(crate) fn custom_model(edit: impl FnOnce(&mut TaskDefinition)) -> Model {
    let mut def = hrc_definition();
    edit(&mut def);
    Model::compile("6-RUS:G6P4", Task::new(def).expect("task"), "custom").expect("model")
}

/// Two valid HRC particles of 6-RUS:G6P4 (the shared fixtures).
pub(crate) const VALID: [[f64; 13]; 2] = [VALID_6_RUS_G6P4, VALID_6_RUS_G6P4_SECOND];

/// A uniform random particle within the layout bounds.
pub(crate) fn uniform_particle(model: &Model, rng: &mut SplitMix64) -> Vec<f64> {
    model.layout().parameters().iter().map(|i| rng.uniform(i.lower, i.upper)).collect()
}

/// A random 6-RUS:G6P4 particle biased toward the HRC geometry: scale 2 m, crank 0.15–0.5 m,
/// rod 1.0–1.8 m, small offsets, base 2.1–2.6 m high, radii well inside their limits.
pub(crate) fn biased_particle(rng: &mut SplitMix64) -> Vec<f64> {
    let sign = |rng: &mut SplitMix64| if rng.next_f64() < 0.5 { -1.0 } else { 1.0 };
    let half_pi = std::f64::consts::FRAC_PI_2;
    let s = 2.0;
    vec![
        s,
        sign(rng) * rng.uniform(0.15, 0.5) / s,
        sign(rng) * rng.uniform(1.0, 1.8) / s,
        rng.uniform(0.0, half_pi),
        rng.uniform(0.0, half_pi),
        rng.uniform(-0.1, 0.1) / s,
        rng.uniform(-0.1, 0.1) / s,
        rng.uniform(2.1, 2.6),
        rng.uniform(-PI, PI),
        rng.uniform(0.15, 0.5),
        rng.uniform(0.05, 0.2),
        rng.uniform(0.2, 1.0),
        rng.uniform(0.2, 1.2),
    ]
}

/// [`super::evaluate`] of `p` with a new workspace.
pub(crate) fn evaluate_fresh(model: &Model, p: &[f64]) -> Evaluation {
    super::evaluate(model, p, &mut Workspace::new(model))
}

/// The flat record with `eval_us = 0`, as bits (NaN payloads included).
pub(crate) fn record_bits(model: &Model, e: &Evaluation) -> Vec<u64> {
    let mut out = vec![0.0; model.record().width()];
    e.write_record(model.record(), 0.0, &mut out);
    out.iter().map(|v| v.to_bits()).collect()
}

/// Invariants every evaluation satisfies (docs/model.md §5.2, §5.4, §5.7).
pub(crate) fn check_invariants(model: &Model, e: &Evaluation) {
    let record = model.record();
    assert!(e.fval.is_finite(), "{}: fval {}", e.stage, e.fval);
    assert!(e.stage.band().contains(e.fval), "{} = {:e} outside its band", e.stage, e.fval);
    let h = record.constraint_index(Constraint::Hierarchy).unwrap();
    let hierarchy = e.constraints[h];
    if e.stage.is_valid() {
        assert_eq!(hierarchy, -1.0);
        for k in 0..record.n_objectives() {
            assert!((0.0..=999.999).contains(&e.objectives[k]), "{}", record.objectives[k]);
        }
        for (k, c) in record.constraints.iter().enumerate() {
            assert!(!e.constraints[k].is_nan(), "valid particle with unreached {}", c.constraint);
            if c.hard {
                assert!(e.constraints[k] <= 0.0, "valid particle violates hard {}", c.constraint);
            }
        }
        assert!(e.assembly_mode.is_some());
    } else {
        assert!((hierarchy - (1.0 + (e.fval / 1e3).log10())).abs() < 1e-12);
        assert!(e.objectives[..record.n_objectives()].iter().all(|&o| o == e.fval));
    }
    // The elbow signs belong to the chosen mode (docs/model.md §2.3), and the record carries both.
    assert_eq!(e.elbow_signs.is_some(), e.assembly_mode.is_some(), "{}", e.stage);
    let mut out = vec![0.0; record.width()];
    e.write_record(record, 0.0, &mut out);
    let (back, _) = Evaluation::read_record(record, &out).expect("own record");
    assert_eq!((back.assembly_mode, back.elbow_signs), (e.assembly_mode, e.elbow_signs));
    assert_eq!(back.link_section.map(f64::to_bits), e.link_section.map(f64::to_bits));
}

/// One assembly mode of a particle after groups 1–4 (docs/model.md §5.1): its context, the workspace
/// with the mode's stored samples, and the values reached so far — the input of group 5.
pub(super) struct ModeAfterTrajectory<'a> {
    pub pt: Particle<'a>,
    pub ws: Workspace,
    pub mode: AssemblyMode,
    pub values: ModeValues,
}

/// The particle context of `p` with its assembly modes in `ws` (groups 1–3 of the particle
/// passed), or `None`.
pub(super) fn particle_with_modes<'a>(
    model: &'a Model,
    p: &[f64],
    ws: &mut Workspace,
) -> Option<Particle<'a>> {
    ws.reset();
    let desc = model.layout().to_robot(p).ok()?;
    if parameter_checks(model, &desc).is_some() {
        return None;
    }
    let pt = particle(model, desc, p, ws).ok()?;
    particle_checks(&pt, ws).ok()?;
    Some(pt)
}

/// Assembly mode `index` of `p` through groups 3 and 4, `None` if they end it.
pub(super) fn mode_after_trajectory<'a>(
    model: &'a Model,
    p: &[f64],
    index: u8,
) -> Option<ModeAfterTrajectory<'a>> {
    let mut ws = Workspace::new(model);
    let pt = particle_with_modes(model, p, &mut ws)?;
    let mode = *ws.assembly.modes().iter().find(|m| m.index == usize::from(index))?;
    let mut values = ModeValues::new();
    mode_checks(&pt, &mut ws, &mode, &mut values).ok()?;
    mode_trajectory(&pt, &mut ws, &mode, &mut values).ok()?;
    Some(ModeAfterTrajectory { pt, ws, mode, values })
}

/// Assembly mode chosen for `p` by [`super::evaluate`] on `model`.
pub(crate) fn chosen_mode(model: &Model, p: &[f64]) -> u8 {
    evaluate_fresh(model, p).assembly_mode.expect("an assembly mode")
}
