//! The scrambled Halton sample of `--init feasible` (docs/model.md §5.8): a low-discrepancy point
//! set of the search box whose digits are randomly permuted (random-digit scrambling, Matoušek
//! 1998), every permutation drawn from the swarm's SplitMix64 stream.
//!
//! Coordinate j of point i is `Σ_k σ_{j,k}(a_k(i)) · b_j^−(k+1)` with `a_k(i)` the base-`b_j`
//! digits of i, `b_j` the (j+1)-th prime and `σ_{j,k}` an independent uniform permutation of
//! `0..b_j` per coordinate and digit. Enough digits are taken for full `f64` resolution
//! (`b_j^K ≥ 2⁵³`); the scrambling also permutes the leading zero digits, which removes the
//! correlation of the plain sequence between coordinates of large bases.

use prfit_core::math::SplitMix64;

use super::grid::random_index;

/// `count` points of the box `[lower, upper]` (row-major `count × d`), each coordinate in
/// `[lower_j, upper_j]`; a fixed coordinate (`lower_j = upper_j`) is `lower_j`.
pub(super) fn scrambled_halton(count: usize, lower: &[f64], upper: &[f64], rng: &mut SplitMix64) -> Vec<f64> {
    let bases = primes(lower.len());
    // Per coordinate: the digit permutations, `digits(b)` of them, concatenated.
    let permutations: Vec<Vec<Vec<u64>>> = bases
        .iter()
        .map(|&b| {
            (0..digits(b))
                .map(|_| {
                    let mut sigma: Vec<u64> = (0..b).collect();
                    // Fisher–Yates from the top.
                    for k in (1..sigma.len()).rev() {
                        sigma.swap(k, random_index(rng, k + 1));
                    }
                    sigma
                })
                .collect()
        })
        .collect();
    let mut points = Vec::with_capacity(count * lower.len());
    for i in 0..count as u64 {
        for (j, (&b, sigma)) in bases.iter().zip(&permutations).enumerate() {
            let (mut rest, mut scale, mut u) = (i, 1.0 / b as f64, 0.0);
            for digit_permutation in sigma {
                u += digit_permutation[(rest % b) as usize] as f64 * scale;
                rest /= b;
                scale /= b as f64;
            }
            let (lo, hi) = (lower[j], upper[j]);
            // `u < 1` in exact arithmetic; rounding may reach 1, which the clamp keeps in the box.
            points.push((lo + (hi - lo) * u).min(hi));
        }
    }
    points
}

/// The first `n` primes.
fn primes(n: usize) -> Vec<u64> {
    let mut primes: Vec<u64> = Vec::with_capacity(n);
    let mut candidate = 2;
    while primes.len() < n {
        if primes.iter().take_while(|&&p| p * p <= candidate).all(|&p| candidate % p != 0) {
            primes.push(candidate);
        }
        candidate += 1;
    }
    primes
}

/// Digits of base `b` that resolve 2⁻⁵³: the smallest K with `b^K ≥ 2⁵³`.
fn digits(b: u64) -> usize {
    let mut k = 0;
    let mut power: u128 = 1;
    while power < 1 << 53 {
        power *= u128::from(b);
        k += 1;
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primes_and_digit_counts() {
        assert_eq!(primes(8), [2, 3, 5, 7, 11, 13, 17, 19]);
        assert_eq!(digits(2), 53);
        assert_eq!(digits(3), 34);
        assert_eq!(digits(113), 8);
    }

    #[test]
    fn points_lie_in_the_box_and_are_stratified() {
        let lower = [-2.0, 0.0, 5.0, 1.0];
        let upper = [2.0, 1e-3, 5.0, 3.0];
        let mut rng = SplitMix64::new(17);
        let n = 243;
        let x = scrambled_halton(n, &lower, &upper, &mut rng);
        assert_eq!(x.len(), n * 4);
        for p in x.chunks_exact(4) {
            for j in 0..4 {
                assert!(lower[j] <= p[j] && p[j] <= upper[j], "x[{j}] = {}", p[j]);
            }
            assert_eq!(p[2], 5.0, "fixed coordinate");
        }
        // Base 3 (coordinate 1): 243 = 3⁵ points put exactly one point into each of the 243
        // cells of width 1/243 (scrambling keeps the (0, 1)-sequence property per coordinate).
        let mut cells = vec![0; n];
        for p in x.chunks_exact(4) {
            cells[((p[1] / 1e-3) * n as f64) as usize] += 1;
        }
        assert!(cells.iter().all(|&c| c == 1), "{cells:?}");
        // Base 2 (coordinate 0): 128 of the points in 128 cells of width 4/128, one each.
        let mut cells = vec![0; 128];
        for p in x.chunks_exact(4).take(128) {
            cells[(((p[0] + 2.0) / 4.0) * 128.0) as usize] += 1;
        }
        assert!(cells.iter().all(|&c| c == 1), "{cells:?}");
    }

    #[test]
    fn the_stream_decides_the_scrambling() {
        let sample = |seed| scrambled_halton(16, &[0.0; 3], &[1.0; 3], &mut SplitMix64::new(seed));
        assert_eq!(sample(3), sample(3));
        assert_ne!(sample(3), sample(4));
    }
}
