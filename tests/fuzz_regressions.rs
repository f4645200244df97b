//! Inputs found by the fuzz targets of `tests/fuzz` (cargo-fuzz, README "Fuzzing"), kept as plain
//! tests so the regular suite replays them without libFuzzer.

use prfit_core::input::parse_task_file;
use prfit_core::task::BodyMask;

/// A task with an installation space whose body list is `bodies`.
fn task_with_bodies(bodies: &str) -> String {
    format!(
        "[task]\nmounting = \"floor\"\n[reference_points]\npoints = [[0, 0, 0.6, 0, 0, 0]]\n\
         [[installation_space]]\nshape = \"cylinder\"\np1 = [0, 0, -0.5]\np2 = [0, 0, 1.5]\n\
         radius = 1.2\nbodies = {bodies}\n"
    )
}

/// `task_file` crash: a body number ≥ 8 in `installation_space.bodies` overflowed the shift of
/// the body mask (`1u8 << 65`), a panic wherever overflow checks are on (debug builds, the fuzz
/// build); the file must be rejected with the key path instead (docs/model.md §4.5: bodies are 0 to 6).
#[test]
fn installation_space_body_number_beyond_the_mask_is_rejected() {
    for bodies in ["[0, 65]", "[7]", "[8]", "[63]", "[64]", "[1, 9223372036854775807]"] {
        let e = parse_task_file(&task_with_bodies(bodies)).expect_err(bodies);
        assert_eq!(e.key(), Some("installation_space[0].bodies"), "{bodies}: {e}");
    }
    assert!(parse_task_file(&task_with_bodies("[0, 1, 2, 3, 4, 5, 6]")).is_ok());
    for b in [7, 8, 64, 65, usize::MAX] {
        assert_eq!(BodyMask::from_bodies(&[0, b]), None, "body {b}");
    }
    assert_eq!(BodyMask::from_bodies(&[0, 1, 2, 3, 4, 5, 6]), Some(BodyMask::ALL));
}
