//! Plain-text tables for the human-readable output of the subcommands.

use std::fmt::Display;
use std::io::{self, Write};

/// Column width of a number.
const WIDTH: usize = 14;

/// A number with about 7 significant digits: fixed-point in the usual range, scientific
/// for very small or very large magnitudes.
pub fn num(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || (1e-3..1e6).contains(&a) { format!("{x:.7}") } else { format!("{x:.6e}") }
}

/// A labelled list of numbers on one line: `label  v1  v2 ...`.
pub fn write_row(out: &mut impl Write, label: impl Display, values: &[f64]) -> io::Result<()> {
    write!(out, "{:<12}", label.to_string())?;
    for &v in values {
        write!(out, "{:>WIDTH$}", num(v))?;
    }
    writeln!(out)
}

/// A titled table: header of column labels, then one labelled row per entry.
pub fn write_table<'a, L: Display>(
    out: &mut impl Write,
    title: &str,
    columns: &[&str],
    rows: impl IntoIterator<Item = (L, &'a [f64])>,
) -> io::Result<()> {
    writeln!(out, "\n{title}")?;
    write!(out, "{:<12}", "")?;
    for c in columns {
        write!(out, "{c:>WIDTH$}")?;
    }
    writeln!(out)?;
    for (label, values) in rows {
        write_row(out, label, values)?;
    }
    Ok(())
}

/// Pairs row labels with the rows of a fixed-size matrix, for [`write_table`].
pub fn labelled<'a, L: Copy, const N: usize>(
    labels: &'a [L],
    rows: &'a [[f64; N]],
) -> impl Iterator<Item = (L, &'a [f64])> + 'a {
    labels.iter().copied().zip(rows.iter().map(|r| &r[..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn number_format() {
        assert_eq!(num(73.3967), "73.3967000");
        assert_eq!(num(3.8e-5), "3.800000e-5");
        assert_eq!(num(0.0), "0.0000000");
    }

    #[test]
    fn table_layout() {
        let mut out = Vec::new();
        let row = [1.0, -2.0];
        write_table(&mut out, "T", &["a", "b"], [("r", &row[..])]).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[1], "T");
        assert!(lines[2].ends_with('b') && lines[3].starts_with('r'));
        assert!(lines[3].ends_with("-2.0000000"));
    }
}
