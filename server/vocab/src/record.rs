//! The flat per-particle record (docs/model.md §5.7, §9.3): head fields, objectives, constraints and
//! extras, with widths and offsets as a function of the objective and constraint counts.

use serde::{Deserialize, Serialize};

use crate::stage::{FVAL_INVALID_INPUT, N_STAGES, STAGE_INVALID_INPUT, stage_name};

/// Leading fields of every record: `fval`, `stage_code`, `assembly_mode`, `eval_us` (docs/model.md §9.3).
pub const RECORD_HEAD: [&str; 4] = ["fval", "stage_code", "assembly_mode", "eval_us"];

/// Layout of one per-particle record (docs/model.md §5.7, §9.3):
/// `[fval, stage_code, assembly_mode, eval_us, obj_norm[n_obj], obj_phys[n_obj], g[n_con], extras[n_extras]]`.
///
/// All entries are `f64`; integers (`stage_code`, `assembly_mode`) are exact small integers;
/// `null` (not reached / not applicable) is NaN. Objective and constraint order is the model layout.
/// The extras are further physical values of the model ([`RECORD_EXTRAS`] for the fitness
/// models, none for `null:<d>`).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct RecordLayout {
    /// Number of objectives (`obj_norm` and `obj_phys` each have this many entries).
    pub n_objectives: u32,
    /// Number of raw constraint values `g` (≤ 0 feasible).
    pub n_constraints: u32,
    /// Number of trailing physical extras after the constraints (docs/model.md §5.7).
    #[serde(default)]
    pub n_extras: u32,
}

/// Names of the record extras of the fitness models, in record order (docs/model.md §5.7): the link
/// tube section chosen by the design optimization of docs/model.md §7, outer diameter and wall
/// thickness in m, NaN when it did not run; then the elbow sign `s_i ∈ {−1, 0, +1}` of every leg
/// of the chosen assembly mode (docs/model.md §2.3), NaN when no mode was formed.
pub const RECORD_EXTRAS: [&str; 8] = [
    "link_outer_diameter",
    "link_wall_thickness",
    "elbow_sign_1",
    "elbow_sign_2",
    "elbow_sign_3",
    "elbow_sign_4",
    "elbow_sign_5",
    "elbow_sign_6",
];

/// Units of the [`RECORD_EXTRAS`], in the same order (`1` = dimensionless).
pub const RECORD_EXTRA_UNITS: [&str; 8] = ["m", "m", "1", "1", "1", "1", "1", "1"];

impl RecordLayout {
    /// Number of leading scalar fields (`fval`, `stage_code`, `assembly_mode`, `eval_us`).
    pub const FIXED: usize = RECORD_HEAD.len();
    /// Offset of `fval`.
    pub const FVAL: usize = 0;
    /// Offset of `stage_code`.
    pub const STAGE_CODE: usize = 1;
    /// Offset of `assembly_mode`.
    pub const ASSEMBLY_MODE: usize = 2;
    /// Offset of `eval_us` (µs; the only entry excluded from bitwise determinism, docs/model.md §5.6).
    pub const EVAL_US: usize = 3;

    /// Layout with `n_objectives` objectives, `n_constraints` constraints and no extras.
    pub const fn new(n_objectives: u32, n_constraints: u32) -> Self {
        Self { n_objectives, n_constraints, n_extras: 0 }
    }

    /// The same layout with `n_extras` trailing extras.
    pub const fn with_extras(self, n_extras: u32) -> Self {
        Self { n_extras, ..self }
    }

    /// Record width in `f64`: `4 + 2·n_objectives + n_constraints + n_extras`.
    pub const fn width(&self) -> usize {
        self.extras_offset() + self.n_extras as usize
    }

    /// Offset of the first normalized objective.
    pub const fn obj_norm_offset(&self) -> usize {
        Self::FIXED
    }

    /// Offset of the first physical objective value.
    pub const fn obj_phys_offset(&self) -> usize {
        Self::FIXED + self.n_objectives as usize
    }

    /// Offset of the first raw constraint value.
    pub const fn constraints_offset(&self) -> usize {
        Self::FIXED + 2 * self.n_objectives as usize
    }

    /// Offset of the first extra (one past the last constraint value).
    pub const fn extras_offset(&self) -> usize {
        self.constraints_offset() + self.n_constraints as usize
    }

    /// View of record `i` of a response payload (`None` if out of range).
    pub fn record<'a>(&self, payload: &'a [f64], i: usize) -> Option<Record<'a>> {
        let w = self.width();
        payload.get(i * w..(i + 1) * w).map(|values| Record { layout: *self, values })
    }
}

/// Borrowed view of one record (docs/model.md §9.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record<'a> {
    layout: RecordLayout,
    values: &'a [f64],
}

impl<'a> Record<'a> {
    /// View of `values` (`values.len()` must equal `layout.width()`).
    pub fn new(layout: RecordLayout, values: &'a [f64]) -> Option<Self> {
        (values.len() == layout.width()).then_some(Self { layout, values })
    }

    /// Raw record values.
    pub fn values(&self) -> &'a [f64] {
        self.values
    }

    /// Scalar fitness (penalty for invalid particles).
    pub fn fval(&self) -> f64 {
        self.values[RecordLayout::FVAL]
    }

    /// Stage code (docs/model.md §5.2); `None` if the entry is not an integer in 0 ..= 46.
    pub fn stage_code(&self) -> Option<u32> {
        let v = self.values[RecordLayout::STAGE_CODE];
        (v >= 0.0 && v < N_STAGES as f64 && v.fract() == 0.0).then_some(v as u32)
    }

    /// Stage name (docs/model.md §5.2).
    pub fn stage(&self) -> Option<&'static str> {
        self.stage_code().and_then(stage_name)
    }

    /// Index of the chosen assembly mode; `None` if null (NaN) or not a non-negative integer.
    pub fn assembly_mode(&self) -> Option<u32> {
        let v = self.values[RecordLayout::ASSEMBLY_MODE];
        (v >= 0.0 && v.fract() == 0.0 && v <= u32::MAX as f64).then_some(v as u32)
    }

    /// Evaluation time of this particle, µs.
    pub fn eval_us(&self) -> f64 {
        self.values[RecordLayout::EVAL_US]
    }

    /// Normalized objectives (to minimize).
    pub fn obj_norm(&self) -> &'a [f64] {
        let o = self.layout.obj_norm_offset();
        &self.values[o..o + self.layout.n_objectives as usize]
    }

    /// Physical objective values (SI units, NaN = not reached).
    pub fn obj_phys(&self) -> &'a [f64] {
        let o = self.layout.obj_phys_offset();
        &self.values[o..o + self.layout.n_objectives as usize]
    }

    /// Raw constraint values (≤ 0 feasible, NaN = not reached).
    pub fn constraints(&self) -> &'a [f64] {
        &self.values[self.layout.constraints_offset()..self.layout.extras_offset()]
    }

    /// Trailing physical extras (SI units, NaN = not reached), e.g. [`RECORD_EXTRAS`].
    pub fn extras(&self) -> &'a [f64] {
        &self.values[self.layout.extras_offset()..]
    }
}

/// Fills `out` (one record of `layout`) with the `invalid_input` result (docs/model.md §5.2, §5.7):
/// `fval` = 1e14, stage 45, assembly mode null, every normalized objective = the penalty, physical
/// values, constraints and extras null. `eval_us` is left unchanged.
pub fn fill_invalid_input_record(layout: RecordLayout, out: &mut [f64]) {
    out[RecordLayout::FVAL] = FVAL_INVALID_INPUT;
    out[RecordLayout::STAGE_CODE] = f64::from(STAGE_INVALID_INPUT);
    out[RecordLayout::ASSEMBLY_MODE] = f64::NAN;
    let (o, p) = (layout.obj_norm_offset(), layout.obj_phys_offset());
    out[o..p].fill(FVAL_INVALID_INPUT);
    out[p..].fill(f64::NAN);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_layout_offsets() {
        let l = RecordLayout::new(3, 2);
        assert_eq!(l.width(), 4 + 6 + 2);
        assert_eq!((l.obj_norm_offset(), l.obj_phys_offset(), l.constraints_offset()), (4, 7, 10));
        let payload: Vec<f64> = (0..2 * l.width()).map(|v| v as f64).collect();
        let r = l.record(&payload, 1).unwrap();
        assert_eq!(r.fval(), 12.0);
        assert_eq!(r.obj_norm(), &[16.0, 17.0, 18.0]);
        assert_eq!(r.obj_phys(), &[19.0, 20.0, 21.0]);
        assert_eq!(r.constraints(), &[22.0, 23.0]);
        assert!(l.record(&payload, 2).is_none());
        assert!(r.extras().is_empty());
        assert_eq!(RECORD_HEAD[RecordLayout::EVAL_US], "eval_us");
    }

    #[test]
    fn record_extras_follow_the_constraints() {
        let l = RecordLayout::new(1, 2).with_extras(RECORD_EXTRAS.len() as u32);
        assert_eq!((l.width(), l.extras_offset()), (4 + 2 + 2 + 8, 8));
        assert_eq!(RECORD_EXTRA_UNITS.len(), RECORD_EXTRAS.len());
        let payload: Vec<f64> = (0..l.width()).map(|v| v as f64).collect();
        let r = l.record(&payload, 0).unwrap();
        assert_eq!(r.constraints(), &[6.0, 7.0]);
        assert_eq!(r.extras(), &[8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0]);
        assert!(Record::new(l, &payload[1..]).is_none());
        let json = serde_json::to_string(&l).unwrap();
        assert_eq!(json, r#"{"n_objectives":1,"n_constraints":2,"n_extras":8}"#);
        let old: RecordLayout = serde_json::from_str(r#"{"n_objectives":1,"n_constraints":2}"#).unwrap();
        assert_eq!(old, RecordLayout::new(1, 2), "n_extras defaults to 0");
    }

    #[test]
    fn invalid_input_record() {
        let l = RecordLayout::new(2, 1);
        let mut out = vec![0.0; l.width()];
        out[RecordLayout::EVAL_US] = 7.0;
        fill_invalid_input_record(l, &mut out);
        let r = Record::new(l, &out).unwrap();
        assert_eq!(r.fval(), 1e14);
        assert_eq!(r.stage(), Some("invalid_input"));
        assert_eq!(r.assembly_mode(), None);
        assert_eq!(r.eval_us(), 7.0);
        assert_eq!(r.obj_norm(), &[1e14, 1e14]);
        assert!(r.obj_phys().iter().chain(r.constraints()).all(|v| v.is_nan()));
    }
}
