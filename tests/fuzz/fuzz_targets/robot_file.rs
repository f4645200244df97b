//! Robot-file parser (docs/interfaces.md §1, `prfit_core::input::parse_robot_file`) on
//! arbitrary UTF-8, followed by what `prfit robot` does with an accepted file: build the robot
//! and analyse one pose (the Case A query of README.md, docs/model.md §8.1).
//!
//! Invariants: never panics; a rejection that names a key path prints it as the message prefix.
#![no_main]

use libfuzzer_sys::fuzz_target;
use prfit_core::analysis::{PoseQuery, analyze_pose};
use prfit_core::robot::Robot;
use prfit_core::input::parse_robot_file;

/// The pose, motion and IK start of the Case A check (m, rad; rad/s; rad/s²; rad).
fn case_a_query() -> PoseQuery {
    let deg = f64::to_radians;
    PoseQuery {
        pose: [0.15, 0.05, 0.45, deg(10.0), deg(-10.0), deg(5.0)],
        velocity: [0.1, -0.05, 0.2, 0.3, -0.2, 0.1],
        acceleration: [1.0, 0.5, -2.0, 2.0, 1.0, -1.5],
        start: [deg(60.0), deg(-120.0), 0.0, 0.0, 0.0, 0.0],
    }
}

fuzz_target!(|text: &str| {
    match parse_robot_file(text) {
        Ok(spec) => {
            let _ = Robot::new(&spec.description);
            let _ = analyze_pose(&spec, &case_a_query());
        }
        Err(e) => {
            let message = e.to_string();
            if let Some(key) = e.key() {
                assert!(message.starts_with(&format!("{key}: ")), "{message}");
            }
        }
    }
});
