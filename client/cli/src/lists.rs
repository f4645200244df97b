//! Comma-separated numeric flag values (`--pose -0.1,0,1,0,0,0`).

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
}
