//! The robot file of a selected design (`designs/<label>.toml`, docs/interfaces.md §5 "Additions"):
//! written by the synthesis export for a committed valid particle of the HRC task, read by
//! `prfit robot`, it reproduces the joint positions of the evaluation (`prfit eval --detail`) at
//! the key poses of the task trajectory.

mod support;

use nalgebra::Vector3;
use prfit_core::evaluation::Model;
use prfit_core::input::write_robot_file;
use prfit_core::kinematics::{LegFrames, leg_fk};
use prfit_core::robot::Robot;
use prfit_core::task::Task;
use prfit_synth::artifacts::design::export_design;
use prfit_testkit::valid::VALID;
use serde_json::Value;
use support::{TempFile, json};

/// Largest distance (m) between a joint position of `prfit robot` and of the evaluation.
const TOLERANCE: f64 = 1e-9;

fn numbers<const N: usize>(v: &Value) -> [f64; N] {
    std::array::from_fn(|k| v[k].as_f64().unwrap_or_else(|| panic!("number at {k}: {v}")))
}

#[test]
fn a_design_file_reproduces_the_evaluation_at_every_key_pose() {
    // One valid particle per leg chain.
    let mut chains: Vec<&str> = Vec::new();
    for set in VALID {
        if chains.contains(&set.chain()) {
            continue;
        }
        chains.push(set.chain());
        let structure = set.structure;
        let p = set.particles[0];
        let model = Model::compile(structure, Task::hrc(), "hrc").expect("model");
        let export = export_design(&model, p).expect("a valid design exports");
        let file = TempFile::new("toml", &write_robot_file(&export.spec).expect("robot file"));

        let params = p.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",");
        let eval =
            json(&["eval", "--structure", structure, &format!("--params={params}"), "--json", "--detail"]);
        assert_eq!(eval[0]["stage"], "valid", "{structure}");
        let detail = eval[0]["detail"].as_array().expect("detail samples");
        let trajectory = model.task().trajectory().expect("the HRC task has a trajectory");
        assert_eq!(detail.len(), trajectory.len(), "{structure}");

        let robot = Robot::new(&export.spec.description);
        let mut frames = LegFrames::default();
        let mut key_poses = 0;
        for (k, _) in trajectory.samples().iter().enumerate().filter(|(_, s)| s.key_pose.is_some()) {
            // The evaluation's pose (base frame) and joint angles at the key pose.
            let x: [f64; 6] = numbers(&detail[k]["x"]);
            let q: [[f64; 6]; 6] = std::array::from_fn(|leg| numbers(&detail[k]["q"][leg]));
            if k == 0 {
                assert_eq!(x, export.start_pose, "{structure}: the file's start pose is the first sample");
            }
            let deg = [x[0], x[1], x[2], x[3].to_degrees(), x[4].to_degrees(), x[5].to_degrees()];
            let pose = format!("--pose={}", deg.map(|v| format!("{v:?}")).join(","));
            let out = json(&["robot", file.path(), &pose, "--json"]);
            assert_eq!(out["converged"], true, "{structure} sample {k}");
            for (leg, q) in q.iter().enumerate() {
                leg_fk(&robot.legs[leg], q, &mut frames);
                for (j, o) in frames.pos.iter().enumerate() {
                    let want = robot.base_frames[leg].transform_point(o);
                    let got = Vector3::from(numbers::<3>(&out["joint_positions"][leg][j]));
                    assert!(
                        (got - want).norm() < TOLERANCE,
                        "{structure} sample {k} leg {} O{j}: prfit robot {got:?}, evaluation {want:?}",
                        leg + 1
                    );
                }
            }
            key_poses += 1;
        }
        assert!(key_poses >= 2, "{structure}: {key_poses} key poses");
    }
    assert_eq!(chains.len(), 5, "every leg chain has a committed valid particle");
}
