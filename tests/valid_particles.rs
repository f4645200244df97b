//! The shared valid particles of `prfit_testkit::valid` stay valid on the built-in HRC task: stage
//! `valid`, an aggregate in band 0, finite in-range objectives and every hard limit held
//! (docs/model.md §4.4, §5.2, §5.4).

use prfit_core::evaluation::{MAX_NORMALIZED, Model, Stage, Workspace, evaluate};
use prfit_core::task::Task;
use prfit_testkit::valid::{VALID, ValidSet};

fn check(set: &ValidSet) {
    let structure = set.structure;
    let model = Model::compile(structure, Task::hrc(), "hrc").expect("admitted structure");
    let mut ws = Workspace::new(&model);
    let n_obj = model.record().n_objectives();
    for p in set.particles {
        assert_eq!(p.len(), model.dimension(), "{structure}: parameter count");
        let e = evaluate(&model, p, &mut ws);
        assert_eq!(e.stage, Stage::Valid, "{structure}: {p:?} → {e:?}");
        assert!(e.fval.is_finite() && Stage::Valid.band().contains(e.fval), "{structure}: fval {}", e.fval);
        assert!(e.assembly_mode.is_some_and(|m| m < 64), "{structure}: mode");
        for k in 0..n_obj {
            let (norm, phys) = (e.objectives[k], e.physical[k]);
            assert!(
                norm.is_finite() && (0.0..=MAX_NORMALIZED).contains(&norm),
                "{structure}: objective {k} = {norm}"
            );
            assert!(phys.is_finite(), "{structure}: physical {k} = {phys}");
        }
        for (info, g) in model.record().constraints.iter().zip(&e.constraints) {
            if info.hard {
                assert!(*g <= 0.0, "{structure}: hard constraint {:?} = {g}", info.constraint);
            }
        }
    }
}

#[test]
fn valid_particles_of_five_chains_stay_valid() {
    let mut chains: Vec<&str> = VALID.iter().map(ValidSet::chain).collect();
    chains.dedup();
    assert_eq!(
        chains,
        ["6-RUS", "6-RRRS", "6-RURU", "6-RRUU", "6-RUUR"],
        "one or more sets per chain, grouped"
    );
    for chain in chains {
        let n: usize = VALID.iter().filter(|s| s.chain() == chain).map(|s| s.particles.len()).sum();
        assert!(n >= 3, "{chain}: {n} valid particles, at least three expected");
    }
    for set in VALID {
        assert!(!set.particles.is_empty(), "{}", set.structure);
        check(set);
    }
}
