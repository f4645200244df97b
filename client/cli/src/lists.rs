//! Flag values beyond what clap parses itself: comma-separated numbers (`--pose -0.1,0,1,0,0,0`),
//! positive counts (`--threads`, `--batch`, `--repeat`) and the worker-thread count.

use std::num::NonZeroUsize;

/// Parses exactly `N` comma-separated finite numbers; whitespace around each is ignored.
/// Used as a clap `value_parser`, so the message ends up in clap's usage error.
pub fn parse_list<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("expected {N} comma-separated numbers, got {}", parts.len()));
    }
    let mut out = [0.0; N];
    for (i, (slot, part)) in out.iter_mut().zip(&parts).enumerate() {
        let x: f64 = part.parse().map_err(|_| format!("value {} (`{part}`) is not a number", i + 1))?;
        if !x.is_finite() {
            return Err(format!("value {} (`{part}`) is not finite", i + 1));
        }
        *slot = x;
    }
    Ok(out)
}

/// Parses a positive integer (1, 2, ...); whitespace around it is ignored. A clap
/// `value_parser`: clap prefixes the message with the flag and the value given.
pub fn parse_positive(s: &str) -> Result<NonZeroUsize, String> {
    s.trim()
        .parse::<usize>()
        .ok()
        .and_then(NonZeroUsize::new)
        .ok_or_else(|| format!("must be a positive integer, got `{}`", s.escape_debug()))
}

/// The worker-thread count of a rayon pool for `--threads` (`requested`): at most the
/// `available` cores (`std::thread::available_parallelism`). More are not started, as they only
/// cost memory and switches; a stderr warning says so. `0` (rayon's default, all cores) when
/// the flag is not given.
pub fn worker_threads(requested: Option<NonZeroUsize>, available: NonZeroUsize) -> usize {
    match requested {
        None => 0,
        Some(n) if n > available => {
            crate::warn(&format!("--threads {n} exceeds the {available} available cores; using {available}"));
            available.get()
        }
        Some(n) => n.get(),
    }
}

/// The cores this process may run on (1 when the system cannot tell).
pub fn available_cores() -> NonZeroUsize {
    std::thread::available_parallelism().unwrap_or(NonZeroUsize::MIN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lists() {
        assert_eq!(parse_list::<3>("-0.1, 2,3e-1"), Ok([-0.1, 2.0, 0.3]));
        assert!(parse_list::<3>("1,2").unwrap_err().contains("expected 3"));
        assert!(parse_list::<2>("1,x").unwrap_err().contains("`x`"));
        assert!(parse_list::<2>("1,NaN").unwrap_err().contains("not finite"));
        assert!(parse_list::<2>("1,,2").is_err());
    }

    #[test]
    fn positive_integers() {
        assert_eq!(parse_positive(" 3 ").map(NonZeroUsize::get), Ok(3));
        for bad in ["0", "-1", "1.5", "", "x"] {
            assert!(parse_positive(bad).unwrap_err().starts_with("must be a positive integer"), "{bad}");
        }
    }

    #[test]
    fn threads_are_capped_at_the_cores() {
        let two = NonZeroUsize::new(2).unwrap();
        assert_eq!(worker_threads(None, two), 0);
        assert_eq!(worker_threads(NonZeroUsize::new(1), two), 1);
        assert_eq!(worker_threads(NonZeroUsize::new(2), two), 2);
        assert_eq!(worker_threads(NonZeroUsize::new(100_000), two), 2);
    }
}
