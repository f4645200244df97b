//! Convergence of the swarms (docs/interfaces.md §5 `figures/convergence.svg`, `summary.json`):
//! per structure and iteration the number of valid particles so far and the hypervolume of the
//! structure's f3–f4 front, computed from the stored particles alone (each knows its iteration).
//!
//! The hypervolume is taken in the normalized objectives (docs/model.md §5.3, both minimized) with
//! the fixed reference point [`REFERENCE`] = (f3 = 100, f4 = 1000): 100 is the normalized f3 of
//! zero clearance (`d → 0⁺`), 1000 the normalized f4 of an unbounded mass. It is reported as the
//! dominated fraction of the box `[0, 100] × [0, 1000]`, so 0 = no valid design with clearance
//! and 1 = the unreachable ideal. A front counts as still moving when its hypervolume grew by
//! more than [`MOVING_THRESHOLD`] over the last [`WINDOW_FRACTION`] of the iterations.

use prfit_core::pareto::hypervolume_2d;

use crate::data::StructureRun;

/// The objectives of the convergence front.
pub const OBJECTIVES: [&str; 2] = ["f3", "f4"];

/// Reference point of the hypervolume in normalized (f3, f4).
pub const REFERENCE: [f64; 2] = [100.0, 1000.0];

/// Share of the iterations after the initial swarm that the moving test looks back over (at least
/// one iteration).
pub const WINDOW_FRACTION: f64 = 0.1;

/// Relative hypervolume growth over the window above which a front is still moving (1 %).
pub const MOVING_THRESHOLD: f64 = 0.01;

/// How the front developed over the last iterations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontTrend {
    /// Iterations looked back over: `max(1, ⌈WINDOW_FRACTION · T⌉)` of the `T` iterations after
    /// the initial swarm.
    pub window: usize,
    /// Relative growth of the hypervolume over the window; `None` if the front appeared within
    /// the window (hypervolume 0 at its start).
    pub growth: Option<f64>,
    /// Whether the front is still moving: growth above [`MOVING_THRESHOLD`] or a new front.
    pub moving: bool,
}

/// The convergence data of one structure; index = iteration (0 = initial swarm).
#[derive(Clone, Debug, PartialEq)]
pub struct Convergence {
    /// Valid particles evaluated up to and including each iteration.
    pub valid_so_far: Vec<usize>,
    /// Dominated fraction of the reference box by the f3–f4 front of the valid particles up to
    /// each iteration; `None` if the structure does not report f3 and f4.
    pub hypervolume: Option<Vec<f64>>,
    /// The trend of the front at the end; `None` without a front at the end, without f3–f4, or
    /// without an iteration after the initial swarm.
    pub trend: Option<FrontTrend>,
}

/// Computes the convergence data of `run`: one entry per iteration `0 ..= max(run.iterations,
/// largest particle iteration)`.
pub fn convergence(run: &StructureRun) -> Convergence {
    let last = run.particles.iter().map(|p| p.iteration).max().unwrap_or(0).max(run.iterations);
    let n = last as usize + 1;
    let mut valid_new = vec![0usize; n];
    let mut points_new: Vec<Vec<[f64; 2]>> = vec![Vec::new(); n];
    let axes = OBJECTIVES.map(|name| run.objective_index(name));
    for p in run.particles.iter().filter(|p| p.is_valid()) {
        let t = p.iteration as usize;
        valid_new[t] += 1;
        if let [Some(a), Some(b)] = axes {
            let point = [p.norm[a], p.norm[b]];
            if point.iter().all(|v| v.is_finite()) {
                points_new[t].push(point);
            }
        }
    }
    let valid_so_far = valid_new
        .iter()
        .scan(0, |sum, &v| {
            *sum += v;
            Some(*sum)
        })
        .collect();
    let hypervolume = axes.iter().all(Option::is_some).then(|| {
        let area = REFERENCE[0] * REFERENCE[1];
        let mut points: Vec<[f64; 2]> = Vec::new();
        points_new
            .iter()
            .map(|new| {
                points.extend_from_slice(new);
                hypervolume_2d(&points, REFERENCE) / area
            })
            .collect::<Vec<f64>>()
    });
    let trend = hypervolume.as_deref().and_then(trend);
    Convergence { valid_so_far, hypervolume, trend }
}

/// What the figure legend and the report say about a front's trend: `still moving (+4.2 %)`,
/// `settled (+0.3 %)`, `still moving (new front …)` or `no f3–f4 front to judge`.
pub fn describe(trend: Option<&FrontTrend>) -> String {
    match trend {
        None => "no f3–f4 front to judge".to_owned(),
        Some(FrontTrend { growth: None, window, .. }) => {
            format!("still moving (new front in the last {window} iterations)")
        }
        Some(FrontTrend { growth: Some(g), moving, .. }) => {
            format!("{} ({:+.1} %)", if *moving { "still moving" } else { "settled" }, 100.0 * g)
        }
    }
}

/// The trend of a hypervolume series (see [`FrontTrend`]).
fn trend(hv: &[f64]) -> Option<FrontTrend> {
    let iterations = hv.len().checked_sub(1).filter(|&t| t > 0)?;
    let end = hv[iterations];
    if !(end > 0.0) {
        return None;
    }
    let window = ((WINDOW_FRACTION * iterations as f64).ceil() as usize).clamp(1, iterations);
    let start = hv[iterations - window];
    let growth = (start > 0.0).then(|| (end - start) / start);
    Some(FrontTrend { window, growth, moving: growth.is_none_or(|g| g > MOVING_THRESHOLD) })
}

#[cfg(test)]
mod tests {
    use prfit_core::evaluation::Stage;

    use super::*;
    use crate::data::tests::sample_result;

    /// A run of the sample's 6-RUS:G6P4 with the given (iteration, valid, f3, f4) particles.
    fn run_with(particles: &[(u32, bool, f64, f64)], iterations: u32) -> StructureRun {
        let r = sample_result();
        let mut run = r.structures[0].clone();
        let (valid, invalid) = (run.particles[0].clone(), run.particles[1].clone());
        run.particles = particles
            .iter()
            .map(|&(it, ok, f3, f4)| {
                let mut p = if ok { valid.clone() } else { invalid.clone() };
                p.iteration = it;
                p.norm[1] = f3;
                p.norm[2] = f4;
                p
            })
            .collect();
        run.iterations = iterations;
        run
    }

    #[test]
    fn hypervolume_of_constructed_fronts() {
        // Iteration 0: one point (50, 500): area (100 − 50)(1000 − 500) = 25 000 of 100 000.
        // Iteration 1: (20, 800) adds (100 − 20)(800 − 500)... as a staircase: the union of
        // [50, 100] × [500, 1000] and [20, 100] × [800, 1000] = 25 000 + 30 · 200 = 31 000.
        // Iteration 2: a dominated point (60, 600) and an invalid ideal one change nothing.
        // Iteration 3: a point beyond the reference (f3 = 150, no clearance) changes nothing.
        let run = run_with(
            &[
                (0, true, 50.0, 500.0),
                (0, false, 0.0, 0.0),
                (1, true, 20.0, 800.0),
                (2, true, 60.0, 600.0),
                (2, false, 0.0, 0.0),
                (3, true, 150.0, 10.0),
            ],
            3,
        );
        let c = convergence(&run);
        assert_eq!(c.valid_so_far, [1, 2, 3, 4]);
        assert_eq!(c.hypervolume, Some(vec![0.25, 0.31, 0.31, 0.31]));
        // Window ⌈0.1 · 3⌉ = 1 iteration: 0.31 → 0.31, settled.
        assert_eq!(c.trend, Some(FrontTrend { window: 1, growth: Some(0.0), moving: false }));
        // Agrees with the exact area of the union of boxes on a grid of unit cells.
        let pts = [[50.0, 500.0], [20.0, 800.0], [60.0, 600.0]];
        let cells = (0..100)
            .flat_map(|x| (0..1000).map(move |y| (x as f64 + 0.5, y as f64 + 0.5)))
            .filter(|&(x, y)| pts.iter().any(|p| p[0] <= x && p[1] <= y))
            .count();
        assert_eq!(cells as f64 / 1e5, 0.31);
    }

    #[test]
    fn trend_flags_moving_and_new_fronts() {
        // 20 iterations: window 2; the front improves in the last iteration by 10 %.
        let mut particles = vec![(0, true, 50.0, 500.0)];
        particles.push((20, true, 45.0, 500.0));
        let c = convergence(&run_with(&particles, 20));
        let hv = c.hypervolume.as_ref().unwrap();
        assert_eq!(hv.len(), 21);
        assert_eq!((hv[18], hv[20]), (0.25, 0.275));
        let t = c.trend.unwrap();
        assert_eq!(t.window, 2);
        assert!((t.growth.unwrap() - 0.1).abs() < 1e-12 && t.moving);
        // A front that first appears in the window is moving without a growth figure.
        let c = convergence(&run_with(&[(0, false, 0.0, 0.0), (10, true, 50.0, 500.0)], 10));
        assert_eq!(c.trend, Some(FrontTrend { window: 1, growth: None, moving: true }));
        // No valid design: no trend; no iteration after the initial swarm: no trend.
        assert_eq!(convergence(&run_with(&[(0, false, 0.0, 0.0), (4, false, 0.0, 0.0)], 4)).trend, None);
        assert_eq!(convergence(&run_with(&[(0, true, 50.0, 500.0)], 0)).trend, None);
    }

    #[test]
    fn trend_descriptions() {
        assert_eq!(describe(None), "no f3–f4 front to judge");
        let moving = FrontTrend { window: 2, growth: Some(0.042), moving: true };
        assert_eq!(describe(Some(&moving)), "still moving (+4.2 %)");
        let settled = FrontTrend { window: 2, growth: Some(0.001), moving: false };
        assert_eq!(describe(Some(&settled)), "settled (+0.1 %)");
        let new = FrontTrend { window: 3, growth: None, moving: true };
        assert!(describe(Some(&new)).contains("new front in the last 3 iterations"));
    }

    #[test]
    fn without_f3_and_f4_only_the_valid_counts() {
        let mut run = run_with(&[(0, true, 50.0, 500.0), (1, true, 40.0, 500.0)], 1);
        run.objectives[1].name = "mass".into();
        let c = convergence(&run);
        assert_eq!(c.valid_so_far, [1, 2]);
        assert_eq!((c.hypervolume, c.trend), (None, None));
    }

    #[test]
    fn same_particles_give_identical_data() {
        let r = sample_result();
        let a: Vec<Convergence> = r.structures.iter().map(convergence).collect();
        let b: Vec<Convergence> = r.clone().structures.iter().map(convergence).collect();
        assert_eq!(a, b);
        assert!(r.structures[0].particles.iter().any(|p| p.stage != Stage::Valid));
        assert_eq!(a[0].valid_so_far, [1, 3]);
    }
}
