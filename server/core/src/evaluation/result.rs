//! The result of evaluating one particle (docs/model.md §5.7) and its flat record form (§9.3).

use prfit_vocab::{Record, RecordLayout as Wire};

use super::model::RecordLayout;
use super::selection::MAX_OBJECTIVES;
use super::stage::Stage;
use crate::task::Constraint;

/// Largest number of reported constraints (docs/model.md §5.4).
pub const MAX_CONSTRAINTS: usize = Constraint::ALL.len();

/// Fitness of one particle. Arrays are in [`RecordLayout`] order; only the first
/// `n_objectives`/`n_constraints` entries are meaningful. `NaN` = not reached (`null`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    /// Reference-compatible scalar: the penalty if invalid, else the aggregate (docs/model.md §5.2).
    pub fval: f64,
    /// First violated constraint or `valid`.
    pub stage: Stage,
    /// Index of the chosen assembly mode (docs/model.md §2.3), if any mode was formed.
    pub assembly_mode: Option<u8>,
    /// Normalized objectives (to minimize; the penalty for invalid particles, docs/model.md §5.7).
    pub objectives: [f64; MAX_OBJECTIVES],
    /// Physical objective values (SI units), `NaN` if not reached.
    pub physical: [f64; MAX_OBJECTIVES],
    /// Raw constraint values G, ≤ 0 feasible, `NaN` if not reached (docs/model.md §5.4).
    pub constraints: [f64; MAX_CONSTRAINTS],
    /// Link section after the design optimization (docs/model.md §7): outer diameter and wall
    /// thickness (m), `NaN` if it did not run.
    pub link_section: [f64; 2],
    /// Elbow sign `s_i ∈ {−1, 0, +1}` of every leg of the chosen assembly mode at the first IK
    /// point (docs/model.md §2.3), if any mode was formed.
    pub elbow_signs: Option<[i8; 6]>,
}

/// Offset of the first elbow sign in the record extras (after the link section).
const ELBOW_SIGNS_EXTRA: usize = 2;

impl Evaluation {
    /// An evaluation that stopped at `stage` with penalty `fval` before anything was computed:
    /// every objective equals the penalty, physical and constraint values are unreached, except
    /// the hierarchy value.
    pub fn penalty(stage: Stage, fval: f64, record: &RecordLayout) -> Self {
        let mut e = Evaluation {
            fval,
            stage,
            assembly_mode: None,
            objectives: [f64::NAN; MAX_OBJECTIVES],
            physical: [f64::NAN; MAX_OBJECTIVES],
            constraints: [f64::NAN; MAX_CONSTRAINTS],
            link_section: [f64::NAN; 2],
            elbow_signs: None,
        };
        e.objectives[..record.n_objectives()].fill(fval);
        e
    }

    /// Writes the flat record `[fval, stage_code, assembly_mode, eval_us, obj_norm, obj_phys, g,
    /// extras]` (docs/model.md §9.3) into `out` (length [`RecordLayout::width`]).
    ///
    /// # Panics
    /// If `out.len()` differs from the record width (a caller bug, never client data).
    pub fn write_record(&self, record: &RecordLayout, eval_us: f64, out: &mut [f64]) {
        let (n_obj, n_con, wire) = (record.n_objectives(), record.n_constraints(), record.wire());
        assert_eq!(out.len(), wire.width(), "record buffer length");
        out[Wire::FVAL] = self.fval;
        out[Wire::STAGE_CODE] = f64::from(self.stage.code());
        out[Wire::ASSEMBLY_MODE] = self.assembly_mode.map_or(f64::NAN, f64::from);
        out[Wire::EVAL_US] = eval_us;
        out[wire.obj_norm_offset()..][..n_obj].copy_from_slice(&self.objectives[..n_obj]);
        out[wire.obj_phys_offset()..][..n_obj].copy_from_slice(&self.physical[..n_obj]);
        out[wire.constraints_offset()..][..n_con].copy_from_slice(&self.constraints[..n_con]);
        let extras = &mut out[wire.extras_offset()..];
        extras[..ELBOW_SIGNS_EXTRA].copy_from_slice(&self.link_section);
        let signs = &mut extras[ELBOW_SIGNS_EXTRA..];
        match self.elbow_signs {
            Some(s) => signs.iter_mut().zip(s).for_each(|(v, s)| *v = f64::from(s)),
            None => signs.fill(f64::NAN),
        }
    }

    /// Reads a record written by [`Evaluation::write_record`]; returns the evaluation and `eval_us`.
    /// `None` if the length or the stage code is invalid.
    pub fn read_record(record: &RecordLayout, values: &[f64]) -> Option<(Self, f64)> {
        let (n_obj, n_con) = (record.n_objectives(), record.n_constraints());
        let r = Record::new(record.wire(), values)?;
        let stage = Stage::from_code(u8::try_from(r.stage_code()?).ok()?)?;
        let mode = values[Wire::ASSEMBLY_MODE];
        let assembly_mode = (mode.is_finite() && (0.0..64.0).contains(&mode)).then_some(mode as u8);
        let mut e = Evaluation {
            fval: r.fval(),
            stage,
            assembly_mode,
            objectives: [f64::NAN; MAX_OBJECTIVES],
            physical: [f64::NAN; MAX_OBJECTIVES],
            constraints: [f64::NAN; MAX_CONSTRAINTS],
            link_section: [f64::NAN; 2],
            elbow_signs: None,
        };
        e.objectives[..n_obj].copy_from_slice(r.obj_norm());
        e.physical[..n_obj].copy_from_slice(r.obj_phys());
        e.constraints[..n_con].copy_from_slice(r.constraints());
        let (section, signs) = r.extras().split_at(ELBOW_SIGNS_EXTRA);
        e.link_section.copy_from_slice(section);
        e.elbow_signs = elbow_signs(signs);
        Some((e, r.eval_us()))
    }
}

/// The elbow signs of a record: six values −1, 0 or +1, else `None` (NaN: no mode was formed).
fn elbow_signs(values: &[f64]) -> Option<[i8; 6]> {
    let mut signs = [0i8; 6];
    if values.len() != signs.len() {
        return None;
    }
    for (s, &v) in signs.iter_mut().zip(values) {
        *s = if v == 1.0 {
            1
        } else if v == -1.0 {
            -1
        } else if v == 0.0 {
            0
        } else {
            return None;
        };
    }
    Some(signs)
}
