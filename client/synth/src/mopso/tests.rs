use super::*;
use prfit_core::pareto::{dominates, hypervolume_2d, non_dominated};

/// ZDT1 (`convex = true`) or ZDT2 of `x ∈ [0, 1]ᵈ`.
fn zdt(x: &[f64], convex: bool) -> [f64; 2] {
    let f1 = x[0];
    let g = 1.0 + 9.0 * x[1..].iter().sum::<f64>() / (x.len() - 1) as f64;
    let r = f1 / g;
    [f1, g * (1.0 - if convex { r.sqrt() } else { r * r })]
}

fn evaluate(mopso: &Mopso, convex: bool) -> Vec<f64> {
    mopso.positions().chunks_exact(mopso.dimension()).flat_map(|x| zdt(x, convex)).collect()
}

fn settings(particles: usize) -> MopsoSettings {
    MopsoSettings { particles, ..MopsoSettings::default() }
}

/// A swarm on ZDT after the initial evaluation and `iterations` more.
fn run_zdt(settings: MopsoSettings, d: usize, iterations: u32, seed: u64, convex: bool) -> Mopso {
    let mut mopso = Mopso::new(settings, &vec![0.0; d], &vec![1.0; d], 2, seed).unwrap();
    for _ in 0..=iterations {
        let f = evaluate(&mopso, convex);
        mopso.tell(&f).unwrap();
    }
    mopso
}

fn hypervolume(mopso: &Mopso) -> f64 {
    let front: Vec<[f64; 2]> = mopso.repository().map(|(_, f)| [f[0], f[1]]).collect();
    hypervolume_2d(&front, [1.0, 1.0])
}

fn assert_repository_invariants(mopso: &Mopso) {
    let rows: Vec<&[f64]> = mopso.repository().map(|(_, f)| f).collect();
    assert!(!rows.is_empty() && rows.len() <= mopso.n_particles());
    assert_eq!(non_dominated(&rows).count(), rows.len(), "repository is non-dominated");
    for (x, _) in mopso.repository() {
        assert_eq!(x.len(), mopso.dimension());
    }
}

/// Bit patterns of everything a run exposes.
fn fingerprint(mopso: &Mopso) -> Vec<u64> {
    let repo = mopso.repository().flat_map(|(x, f)| x.iter().chain(f));
    mopso.positions().iter().chain(mopso.velocities()).chain(repo).map(|v| v.to_bits()).collect()
}

// ZDT1 and ZDT2: 100 particles, the initial swarm + ZDT_ITERATIONS iterations, the reference
// mutation scheme with its default rate 1/d. The reference's velocity reversal at the bounds
// slows convergence onto fronts whose optimum lies on a bound (all ZDT problems: x2..xd = 0), so
// the distance variables are few: observed (seeds 1, 2) ZDT1 in 5 variables 0.634/0.635 of 2/3
// (≈ 0.95), ZDT2 in 2 variables 0.3245/0.3230 of 1/3 (≈ 0.97); in 30 variables 300 iterations
// reach only ≈ 0.4 (ZDT1).
const ZDT_ITERATIONS: u32 = 1000;

fn zdt_settings() -> MopsoSettings {
    MopsoSettings { particles: 100, iterations: ZDT_ITERATIONS, ..MopsoSettings::default() }
}

#[test]
fn zdt1_reaches_the_optimal_hypervolume() {
    for seed in [1, 2] {
        let mopso = run_zdt(zdt_settings(), 5, ZDT_ITERATIONS, seed, true);
        assert_repository_invariants(&mopso);
        assert_eq!(mopso.iteration(), ZDT_ITERATIONS + 1);
        let hv = hypervolume(&mopso);
        assert!(hv >= 0.9 * 2.0 / 3.0, "ZDT1 seed {seed}: HV {hv} of 2/3");
    }
}

#[test]
fn zdt2_reaches_the_optimal_hypervolume() {
    for seed in [1, 2] {
        let mopso = run_zdt(zdt_settings(), 2, ZDT_ITERATIONS, seed, false);
        assert_repository_invariants(&mopso);
        let hv = hypervolume(&mopso);
        assert!(hv >= 0.95 / 3.0, "ZDT2 seed {seed}: HV {hv} of 1/3");
    }
}

#[test]
fn mutation_follows_the_reference_scheme() {
    // Without inertia and attraction the velocity stays zero: only mutation moves particles.
    let still = MopsoSettings { particles: 200, inertia: 0.0, c1: 0.0, c2: 0.0, ..MopsoSettings::default() };
    let d = 10;
    let mut mopso = Mopso::new(still.clone(), &vec![0.0; d], &vec![1.0; d], 2, 21).unwrap();
    let first_third = mopso.positions()[..67 * d].to_vec();
    for _ in 0..10 {
        let before = mopso.positions().to_vec();
        let f: Vec<f64> = before.chunks_exact(d).flat_map(|x| [x[0], 1.0 - x[0]]).collect();
        mopso.tell(&f).unwrap();
        let changed: Vec<usize> = (0..200)
            .filter(|&i| before[i * d..(i + 1) * d] != mopso.positions()[i * d..(i + 1) * d])
            .collect();
        // Thirds of 67, 67, 66: round(67/d) = 7 re-drawn particles of the second third, none of
        // the third without planned iterations.
        assert_eq!(changed.len(), 7, "{changed:?}");
        assert!(changed.iter().all(|&i| (67..134).contains(&i)), "{changed:?}");
    }
    assert_eq!(&mopso.positions()[..67 * d], &first_third[..]);
    // With T planned iterations the last third is re-drawn with the fraction (1 − t/T)^(5d).
    let planned = MopsoSettings { iterations: 2, ..still };
    let mut mopso = Mopso::new(planned, &[0.0], &[1.0], 1, 5).unwrap();
    let before = mopso.positions().to_vec();
    mopso.tell(&before).unwrap();
    // t = 1 of 2: 0.5^5 · 66 ≈ 2 of the third and round(67/1) = 67 of the second third.
    let changed = before.iter().zip(mopso.positions()).filter(|(a, b)| a != b).count();
    assert_eq!(changed, 69);
}

#[test]
fn same_seed_is_bit_identical_other_seed_differs() {
    let a = run_zdt(settings(20), 5, 15, 42, true);
    let b = run_zdt(settings(20), 5, 15, 42, true);
    assert_eq!(a, b);
    assert_eq!(fingerprint(&a), fingerprint(&b));
    let c = run_zdt(settings(20), 5, 15, 43, true);
    assert_ne!(fingerprint(&a), fingerprint(&c));
}

#[test]
fn json_round_trip_continues_bit_identically() {
    let mut a = run_zdt(settings(16), 4, 6, 9, true);
    let json = serde_json::to_string(&a).unwrap();
    let mut b: Mopso = serde_json::from_str(&json).unwrap();
    assert_eq!(a, b);
    assert_eq!(fingerprint(&a), fingerprint(&b));
    for _ in 0..8 {
        let fa = evaluate(&a, true);
        let fb = evaluate(&b, true);
        a.tell(&fa).unwrap();
        b.tell(&fb).unwrap();
    }
    assert_eq!(a.iteration(), 15);
    assert_eq!(fingerprint(&a), fingerprint(&b));
    // Also before the first tell.
    let fresh = Mopso::new(settings(3), &[0.0], &[1.0], 2, 1).unwrap();
    let back: Mopso = serde_json::from_str(&serde_json::to_string(&fresh).unwrap()).unwrap();
    assert_eq!(fresh, back);
}

#[test]
fn inconsistent_checkpoints_are_rejected() {
    let a = run_zdt(settings(8), 3, 2, 5, true);
    let mut value = serde_json::to_value(&a).unwrap();
    value["positions"].as_array_mut().unwrap().pop();
    assert!(serde_json::from_value::<Mopso>(value).is_err());
    let mut value = serde_json::to_value(&a).unwrap();
    value["iteration"] = 0.into();
    assert!(serde_json::from_value::<Mopso>(value).is_err(), "told state claims iteration 0");
    let mut value = serde_json::to_value(&a).unwrap();
    value["lower"][1] = 2.0.into();
    assert!(serde_json::from_value::<Mopso>(value).is_err(), "inverted bounds");
}

#[test]
fn bounds_and_velocity_limit_hold() {
    let lower = [-3.0, 0.0, 2.0, -1e-3];
    let upper = [5.0, 0.1, 2.0, 1e-3];
    let mut mopso = Mopso::new(settings(25), &lower, &upper, 2, 11).unwrap();
    // Objectives that pull towards and beyond the corners.
    let objective = |x: &[f64]| [x[0] + 10.0 * x[1] - 1e3 * x[3], -x[0] - x[1] + 1e3 * x[3]];
    let mut moved = false;
    for _ in 0..40 {
        let f: Vec<f64> = mopso.positions().chunks_exact(4).flat_map(objective).collect();
        mopso.tell(&f).unwrap();
        for (x, v) in mopso.positions().chunks_exact(4).zip(mopso.velocities().chunks_exact(4)) {
            for j in 0..4 {
                assert!(lower[j] <= x[j] && x[j] <= upper[j], "x[{j}] = {}", x[j]);
                let v_max = 0.05 * (upper[j] - lower[j]);
                assert!(v[j].abs() <= v_max, "v[{j}] = {} > {v_max}", v[j]);
            }
            assert_eq!(x[2], 2.0, "fixed parameter");
            moved |= v[0] != 0.0;
        }
        assert_repository_invariants(&mopso);
        assert!(mopso.repository_len() <= 25);
    }
    assert!(moved);
    assert_eq!(mopso.iteration(), 40);
}

#[test]
fn degenerate_fitness_does_not_break_the_grid() {
    // Every particle invalid with the same penalty, then one objective constant.
    let mut mopso = Mopso::new(settings(10), &[0.0; 3], &[1.0; 3], 2, 3).unwrap();
    for _ in 0..5 {
        mopso.tell(&[1e6; 20]).unwrap();
        assert!(mopso.repository_len() <= 10);
        assert!(mopso.positions().iter().all(|x| (0.0..=1.0).contains(x)));
    }
    for _ in 0..5 {
        let f: Vec<f64> = mopso.positions().chunks_exact(3).flat_map(|x| [x[0], 7.0]).collect();
        mopso.tell(&f).unwrap();
        assert_repository_invariants(&mopso);
    }
    // Extreme but finite penalties next to ordinary values (grid spans up to f64::MAX).
    for _ in 0..5 {
        let f: Vec<f64> = mopso
            .positions()
            .chunks_exact(3)
            .flat_map(|x| if x[1] < 0.5 { [f64::MAX, -f64::MAX] } else { [x[0], 1.0 - x[0]] })
            .collect();
        mopso.tell(&f).unwrap();
        assert_repository_invariants(&mopso);
        assert!(mopso.positions().iter().all(|x| (0.0..=1.0).contains(x)));
    }
    // Single objective: the repository holds the best value found.
    let mut single = Mopso::new(settings(6), &[-1.0], &[1.0], 1, 4).unwrap();
    for _ in 0..20 {
        let f: Vec<f64> = single.positions().iter().map(|x| x * x).collect();
        single.tell(&f).unwrap();
    }
    assert_repository_invariants(&single);
    assert!(single.repository().all(|(_, f)| f[0] < 0.01));
}

#[test]
fn invalid_input_is_rejected() {
    let s = settings;
    assert_eq!(
        Mopso::new(s(4), &[0.0], &[1.0, 2.0], 2, 0),
        Err(MopsoError::BoundsLength { lower: 1, upper: 2 })
    );
    assert_eq!(Mopso::new(s(4), &[], &[], 2, 0), Err(MopsoError::NoDimensions));
    assert!(matches!(
        Mopso::new(s(4), &[1.0], &[0.0], 2, 0),
        Err(MopsoError::InvalidBounds { index: 0, .. })
    ));
    for (lo, hi) in [(f64::NAN, 1.0), (0.0, f64::INFINITY), (-f64::MAX, f64::MAX)] {
        assert!(matches!(
            Mopso::new(s(4), &[0.0, lo], &[1.0, hi], 2, 0),
            Err(MopsoError::InvalidBounds { .. })
        ));
    }
    assert_eq!(Mopso::new(s(0), &[0.0], &[1.0], 2, 0), Err(MopsoError::NoParticles));
    assert_eq!(Mopso::new(s(4), &[0.0], &[1.0], 0, 0), Err(MopsoError::NoObjectives));
    let bad = [
        MopsoSettings { inertia: f64::NAN, ..s(4) },
        MopsoSettings { c1: -1.0, ..s(4) },
        MopsoSettings { max_velocity_fraction: f64::INFINITY, ..s(4) },
        MopsoSettings { mutation_rate: Some(1.5), ..s(4) },
        MopsoSettings { grid_divisions: 0, ..s(4) },
        s(usize::MAX),
    ];
    for settings in bad {
        assert!(matches!(Mopso::new(settings, &[0.0], &[1.0], 2, 0), Err(MopsoError::InvalidSetting { .. })));
    }

    let mut mopso = Mopso::new(s(3), &[0.0; 2], &[1.0; 2], 2, 0).unwrap();
    let before = mopso.clone();
    assert_eq!(mopso.tell(&[0.0; 5]), Err(MopsoError::FitnessLength { expected: 6, actual: 5 }));
    let mut f = [0.0; 6];
    f[3] = f64::NAN;
    assert!(matches!(mopso.tell(&f), Err(MopsoError::NonFiniteFitness { particle: 1, objective: 1, .. })));
    f[3] = f64::NEG_INFINITY;
    assert!(mopso.tell(&f).is_err());
    assert_eq!(mopso, before, "a rejected tell changes nothing");
}

#[test]
fn initial_swarm_is_uniform_in_the_bounds() {
    let mopso = Mopso::new(settings(400), &[-2.0, 10.0], &[2.0, 11.0], 3, 8).unwrap();
    assert_eq!((mopso.n_particles(), mopso.dimension(), mopso.n_objectives()), (400, 2, 3));
    assert_eq!(mopso.iteration(), 0);
    assert_eq!(mopso.repository_len(), 0);
    assert!(mopso.velocities().iter().all(|&v| v == 0.0));
    let x: Vec<&[f64]> = mopso.positions().chunks_exact(2).collect();
    assert!(x.iter().all(|p| (-2.0..2.0).contains(&p[0]) && (10.0..11.0).contains(&p[1])));
    let mean = x.iter().map(|p| p[0]).sum::<f64>() / 400.0;
    assert!(mean.abs() < 0.25, "mean {mean}");
}

#[test]
fn constrained_domination_is_feasibility_first() {
    let feasible = Violation::FEASIBLE;
    let slightly = Violation { total: 0.5, penalty: 2e6 };
    let badly = Violation { total: 3.0, penalty: 1e3 };
    let tied = Violation { total: 0.5, penalty: 1e6 };
    let good: &[f64] = &[1.0, 1.0];
    let worse: &[f64] = &[2.0, 2.0];
    let c = Dominance::Constrained;
    // Feasible beats infeasible whatever the fitness; never the other way round.
    assert!(c.dominates((worse, &feasible), (good, &slightly)));
    assert!(!c.dominates((good, &slightly), (worse, &feasible)));
    // Among feasible: Pareto dominance of the fitness.
    assert!(c.dominates((good, &feasible), (worse, &feasible)));
    assert!(!c.dominates((worse, &feasible), (good, &feasible)));
    assert!(!c.dominates(([1.0, 3.0].as_slice(), &feasible), ([2.0, 2.0].as_slice(), &feasible)));
    // Among infeasible: smaller total violation, then smaller penalty; fitness ignored.
    assert!(c.dominates((worse, &slightly), (good, &badly)));
    assert!(!c.dominates((good, &badly), (worse, &slightly)));
    assert!(c.dominates((worse, &tied), (good, &slightly)));
    assert!(!c.dominates((good, &slightly), (good, &slightly)), "irreflexive");
    // The reference rule looks at the fitness only.
    let p = Dominance::Penalty;
    assert!(p.dominates((good, &badly), (worse, &feasible)));
    assert!(!p.dominates((worse, &feasible), (good, &badly)));
    // Flag names round-trip.
    for rule in [Dominance::Penalty, Dominance::Constrained] {
        assert_eq!(rule.to_string().parse::<Dominance>(), Ok(rule));
    }
    for init in [Init::Uniform, Init::Feasible] {
        assert_eq!(init.to_string().parse::<Init>(), Ok(init));
    }
    assert!("halton".parse::<Init>().unwrap_err().contains("uniform, feasible"));
}

#[test]
fn the_reference_rule_ignores_violations() {
    // Penalty dominance with arbitrary violations is the unconstrained swarm, bit for bit.
    let mut plain = Mopso::new(settings(12), &[0.0; 3], &[1.0; 3], 2, 8).unwrap();
    let mut told = plain.clone();
    for t in 0..6 {
        let f = evaluate(&plain, true);
        plain.tell(&f).unwrap();
        let v: Vec<Violation> =
            (0..12).map(|i| Violation { total: ((i + t) % 3) as f64, penalty: i as f64 }).collect();
        told.tell_constrained(&f, &v).unwrap();
        assert_eq!(fingerprint(&plain), fingerprint(&told));
    }
}

/// A constrained test problem on `[0, 1]²`: feasible iff `x0 + x1 ≥ 1.5`, violation
/// `1.5 − x0 − x1`, penalty 1e3 + 1e3 × violation; fitness (x0, x1) for feasible points, the
/// penalty in both objectives otherwise (the encoding of docs/model.md §5.7).
fn corner(x: &[f64]) -> ([f64; 2], Violation) {
    let gap = 1.5 - x[0] - x[1];
    if gap <= 0.0 {
        ([x[0], x[1]], Violation { total: 0.0, penalty: 0.5 * (x[0] + x[1]) })
    } else {
        let penalty = 1e3 * (1.0 + gap);
        ([penalty; 2], Violation { total: gap, penalty })
    }
}

fn tell_corner(mopso: &mut Mopso) -> usize {
    let (f, v): (Vec<[f64; 2]>, Vec<Violation>) = mopso.positions().chunks_exact(2).map(corner).unzip();
    let feasible = v.iter().filter(|v| v.is_feasible()).count();
    mopso.tell_constrained(&f.concat(), &v).unwrap();
    feasible
}

#[test]
fn feasible_init_evaluates_an_oversampled_sample_and_keeps_the_least_penalty() {
    let s = MopsoSettings {
        init: Init::Feasible,
        oversample: 5,
        dominance: Dominance::Constrained,
        ..settings(8)
    };
    let (lower, upper) = ([0.0, 0.0], [1.0, 1.0]);
    let mopso = Mopso::new(s.clone(), &lower, &upper, 2, 3).unwrap();
    assert_eq!(mopso.batch_len(), 40, "oversample × particles positions in the first batch");
    assert_eq!(mopso.n_particles(), 8);
    assert!(mopso.positions().iter().all(|x| (0.0..=1.0).contains(x)));
    // Deterministic per seed, another seed scrambles differently.
    assert_eq!(mopso, Mopso::new(s.clone(), &lower, &upper, 2, 3).unwrap());
    assert_ne!(mopso.positions(), Mopso::new(s.clone(), &lower, &upper, 2, 4).unwrap().positions());
    // A checkpoint before the first tell holds the whole sample.
    let back: Mopso = serde_json::from_str(&serde_json::to_string(&mopso).unwrap()).unwrap();
    assert_eq!(back, mopso);

    let sample: Vec<Vec<f64>> = mopso.positions().chunks_exact(2).map(<[f64]>::to_vec).collect();
    let mut keys: Vec<(f64, f64)> =
        sample.iter().map(|x| corner(x).1).map(|v| (v.total, v.penalty)).collect();
    keys.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut swarm = mopso.clone();
    tell_corner(&mut swarm);
    assert_eq!(swarm.batch_len(), 8, "the swarm proper after the first batch");
    assert_eq!(swarm.iteration(), 1);
    // The personal bests are the 8 sample points of least (violation, penalty), in sample order.
    let kept: Vec<Vec<f64>> = sample
        .iter()
        .filter(|x| {
            let v = corner(x).1;
            (v.total, v.penalty) <= keys[7]
        })
        .cloned()
        .collect();
    assert_eq!(kept.len(), 8);
    assert_eq!(swarm.pbest_positions, kept.concat());
    // Every sample point took part in the repository: it holds the feasible front of all 40.
    let feasible_front: Vec<&Vec<f64>> = sample
        .iter()
        .filter(|x| corner(x).1.is_feasible())
        .filter(|x| {
            !sample.iter().any(|y| corner(y).1.is_feasible() && dominates(&corner(y).0, &corner(x).0))
        })
        .collect();
    assert!(!feasible_front.is_empty());
    let members: Vec<&[f64]> = swarm.repository().map(|(x, _)| x).collect();
    assert_eq!(members.len(), feasible_front.len());
    assert!(feasible_front.iter().all(|x| members.contains(&x.as_slice())));
    // Later batches are the swarm; the state stays consistent through a checkpoint.
    for _ in 0..5 {
        tell_corner(&mut swarm);
        assert_eq!(swarm.batch_len(), 8);
        assert!(swarm.positions().iter().all(|x| (0.0..=1.0).contains(x)));
    }
    let back: Mopso = serde_json::from_str(&serde_json::to_string(&swarm).unwrap()).unwrap();
    assert_eq!(back, swarm);
    // The reference rule keeps the least fval instead (here the same order on this problem).
    let penalty = MopsoSettings { dominance: Dominance::Penalty, ..s };
    let mut reference = Mopso::new(penalty, &lower, &upper, 2, 3).unwrap();
    assert_eq!(reference.positions(), mopso.positions(), "the sample does not depend on the rule");
    tell_corner(&mut reference);
    assert_eq!(reference.pbest_positions, kept.concat());
}

#[test]
fn violations_are_checked() {
    let mut mopso = Mopso::new(settings(2), &[0.0], &[1.0], 1, 0).unwrap();
    let before = mopso.clone();
    let ok = Violation::FEASIBLE;
    assert_eq!(
        mopso.tell_constrained(&[0.0, 0.0], &[ok]),
        Err(MopsoError::ViolationLength { expected: 2, actual: 1 })
    );
    let negative = Violation { total: -1.0, penalty: 0.0 };
    assert!(matches!(
        mopso.tell_constrained(&[0.0, 0.0], &[ok, negative]),
        Err(MopsoError::InvalidViolation { particle: 1, .. })
    ));
    let nan = Violation { total: 1.0, penalty: f64::NAN };
    assert!(mopso.tell_constrained(&[0.0, 0.0], &[nan, ok]).is_err());
    assert_eq!(mopso, before);
    let zero = MopsoSettings { init: Init::Feasible, oversample: 0, ..settings(2) };
    assert!(matches!(
        Mopso::new(zero, &[0.0], &[1.0], 1, 0),
        Err(MopsoError::InvalidSetting { name: "oversample", .. })
    ));
}

#[test]
fn feasible_guidance_adopts_a_valid_leader_and_moves_in_finer_steps() {
    // One valid position (particle 0) among invalid ones: after the first move the repository
    // holds only it, so with feasible guidance every personal best becomes valid and every step
    // stays within 1 % of the range; the reference keeps its 5 % steps.
    let d = 3;
    let violations: Vec<Violation> = (0..12)
        .map(|i| if i == 0 { Violation::FEASIBLE } else { Violation { total: 1.0, penalty: 1e4 + i as f64 } })
        .collect();
    let steps = |guidance| {
        let s = MopsoSettings { particles: 12, guidance, ..MopsoSettings::default() };
        let mut mopso = Mopso::new(s, &vec![0.0; d], &vec![1.0; d], 2, 4).unwrap();
        let f: Vec<f64> = violations
            .iter()
            .zip(mopso.positions().chunks_exact(d))
            .flat_map(|(v, x)| if v.is_feasible() { [x[0], 1.0 - x[0]] } else { [v.penalty; 2] })
            .collect();
        mopso.tell_constrained(&f, &violations).unwrap();
        assert_eq!(mopso.repository_len(), 1);
        mopso.velocities().iter().fold(0.0_f64, |a, v| a.max(v.abs()))
    };
    let guided = steps(Guidance::Feasible);
    assert!(guided > 0.0 && guided <= 0.01 + 1e-15, "largest guided step {guided}");
    let reference = steps(Guidance::Reference);
    assert!(reference > 0.01, "largest reference step {reference}");
}

#[test]
fn restart_redraws_a_swarm_stagnant_without_feasible_designs() {
    // Every position invalid with the same penalty: the least penalty never falls, so the swarm
    // is re-drawn after `restart_after` iterations without improvement, and again after as many
    // more; its next evaluation starts afresh. The state round-trips through JSON mid-way and
    // continues bit for bit. A feasible design stops the restarts; the other guidances never
    // restart.
    let (d, n, after) = (2, 6, 3);
    let flat = vec![Violation { total: 1.0, penalty: 5e3 }; n];
    let tell_flat = |mopso: &mut Mopso| {
        mopso.tell_constrained(&vec![5e3; n * 2], &flat).unwrap();
    };
    let s = MopsoSettings { particles: n, guidance: Guidance::Restart, restart_after: after, ..settings(n) };
    let mut mopso = Mopso::new(s.clone(), &[0.0; 2], &[1.0; 2], 2, 7).unwrap();
    // The first tell sets the least penalty; `after` more without a fall trigger the restart.
    for _ in 0..after {
        tell_flat(&mut mopso);
        assert_eq!(mopso.restarts(), 0);
    }
    tell_flat(&mut mopso);
    assert_eq!(mopso.restarts(), 1);
    assert!(mopso.velocities().iter().all(|&v| v == 0.0), "a restart starts at rest");
    let json = serde_json::to_string(&mopso).unwrap();
    let mut back: Mopso = serde_json::from_str(&json).unwrap();
    assert_eq!(back, mopso);
    // The fresh start's evaluation alone fills the repository: its positions are the redrawn ones.
    let redrawn = mopso.positions().to_vec();
    tell_flat(&mut mopso);
    tell_flat(&mut back);
    assert_eq!(fingerprint(&mopso), fingerprint(&back));
    let members: Vec<&[f64]> = mopso.repository().map(|(x, _)| x).collect();
    assert!(members.iter().all(|x| redrawn.chunks_exact(d).any(|y| y == *x)));
    for _ in 0..after {
        tell_flat(&mut mopso);
    }
    assert_eq!(mopso.restarts(), 2);

    // A feasible particle: no restart however long nothing improves.
    let mut feasible = Mopso::new(s, &[0.0; 2], &[1.0; 2], 2, 7).unwrap();
    let mut with_valid = flat.clone();
    with_valid[0] = Violation::FEASIBLE;
    for _ in 0..3 * after {
        let f: Vec<f64> = (0..n).flat_map(|i| if i == 0 { [0.5, 0.5] } else { [5e3, 5e3] }).collect();
        feasible.tell_constrained(&f, &with_valid).unwrap();
    }
    assert_eq!(feasible.restarts(), 0);
    for guidance in [Guidance::Feasible, Guidance::Reference] {
        let s = MopsoSettings { guidance, restart_after: after, ..settings(n) };
        let mut other = Mopso::new(s, &[0.0; 2], &[1.0; 2], 2, 7).unwrap();
        for _ in 0..3 * after {
            tell_flat(&mut other);
        }
        assert_eq!(other.restarts(), 0, "{guidance}");
    }
    // Falls adding up to less than RESTART_PROGRESS in `after` iterations are no progress; a
    // fall by more in one iteration is.
    let creep = |fall: f64| {
        let s =
            MopsoSettings { particles: n, guidance: Guidance::Restart, restart_after: after, ..settings(n) };
        let mut swarm = Mopso::new(s, &[0.0; 2], &[1.0; 2], 2, 7).unwrap();
        let mut penalty = 5e3;
        for _ in 0..=after {
            let v = vec![Violation { total: 1.0, penalty }; n];
            swarm.tell_constrained(&vec![penalty; n * 2], &v).unwrap();
            penalty *= 1.0 - fall;
        }
        swarm.restarts()
    };
    assert_eq!(creep(RESTART_PROGRESS / (2.0 * f64::from(after))), 1);
    assert_eq!(creep(RESTART_PROGRESS * 2.0), 0);
    let zero = MopsoSettings { restart_after: 0, ..settings(n) };
    assert!(matches!(
        Mopso::new(zero, &[0.0], &[1.0], 1, 0),
        Err(MopsoError::InvalidSetting { name: "restart_after", .. })
    ));
}
