//! FNV-1a-64 (docs/model.md §2.2 seeds) and the model identifier (docs/model.md §9.3).

/// FNV-1a 64-bit hasher over bytes (offset basis `0xcbf29ce484222325`, prime `0x100000001b3`).
#[derive(Clone, Copy, Debug)]
pub struct Fnv1a64(u64);

impl Default for Fnv1a64 {
    fn default() -> Self {
        Self::new()
    }
}

impl Fnv1a64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    /// A hasher in its initial state.
    pub const fn new() -> Self {
        Self(Self::OFFSET)
    }

    /// Feeds bytes.
    pub const fn write(&mut self, bytes: &[u8]) -> &mut Self {
        let mut i = 0;
        while i < bytes.len() {
            self.0 ^= bytes[i] as u64;
            self.0 = self.0.wrapping_mul(Self::PRIME);
            i += 1;
        }
        self
    }

    /// Feeds the little-endian bytes of each value.
    pub fn write_f64s(&mut self, values: &[f64]) -> &mut Self {
        for v in values {
            self.write(&v.to_le_bytes());
        }
        self
    }

    /// The hash value.
    pub const fn finish(&self) -> u64 {
        self.0
    }

    /// FNV-1a-64 of `bytes`.
    pub const fn hash(bytes: &[u8]) -> u64 {
        Self::new().write(bytes).finish()
    }
}

/// FNV-1a-64 of `bytes` ([`Fnv1a64::hash`]).
pub const fn fnv1a64(bytes: &[u8]) -> u64 {
    Fnv1a64::hash(bytes)
}

/// Model identifier of a canonical model description: FNV-1a-64 of its UTF-8 bytes (docs/model.md §9.3);
/// stable across server restarts.
pub fn model_id_of(canonical_description: &str) -> u64 {
    fnv1a64(canonical_description.as_bytes())
}

/// Model identifier of a structure (short name, e.g. `6-RUS:G6P4`) compiled for a task (its
/// canonical source text, `hrc` for the built-in task): [`model_id_of`] the description
/// `"<short name>\n<task source>"`, without building that string.
pub fn model_id(structure_short_name: &str, task_source: &str) -> u64 {
    Fnv1a64::new().write(structure_short_name.as_bytes()).write(b"\n").write(task_source.as_bytes()).finish()
}

/// JSON spelling of a model identifier: 16 lower-case hex digits.
pub fn format_model_id(id: u64) -> String {
    format!("{id:016x}")
}

/// Parses the JSON spelling of a model identifier: exactly 16 lower-case hex digits, the output of
/// [`format_model_id`] (schema/README.md §5). Everything else (fewer or more digits, upper case, a
/// sign, `0x`, whitespace) is `None`, so every identifier has exactly one spelling.
pub fn parse_model_id(s: &str) -> Option<u64> {
    if s.len() != 16 || !s.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')) {
        return None;
    }
    u64::from_str_radix(s, 16).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a64_reference_values() {
        // Published FNV-1a-64 test vectors.
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
        let chunked = Fnv1a64::new().write(b"foo").write(b"").write(b"bar").finish();
        assert_eq!(chunked, fnv1a64(b"foobar"), "streaming equals one call");
        let values = [1.5, -0.0];
        let mut bytes = Vec::new();
        values.iter().for_each(|v: &f64| bytes.extend(v.to_le_bytes()));
        assert_eq!(Fnv1a64::new().write_f64s(&values).finish(), fnv1a64(&bytes));
        assert_eq!(Fnv1a64::default().finish(), Fnv1a64::new().finish());
    }

    #[test]
    fn model_id_is_the_id_of_the_description() {
        assert_eq!(model_id("6-RUS:G6P4", "hrc"), model_id_of("6-RUS:G6P4\nhrc"));
        assert_ne!(model_id("6-RUS:G6P4", "hrc"), model_id("6-RUS:G6P4", "hrc "));
    }

    #[test]
    fn model_ids_have_one_spelling() {
        assert_eq!(format_model_id(1), "0000000000000001");
        for id in [0, 1, 0xdead_beef, model_id_of("null:17"), u64::MAX] {
            assert_eq!(parse_model_id(&format_model_id(id)), Some(id), "{id:#x}");
        }
        assert_eq!(parse_model_id("00000000deadbeef"), Some(0xdead_beef));
        let bad = [
            "+1",
            "+000000000000001",
            "-000000000000001",
            "00000000DEADBEEF",
            "00000000DeadBeef",
            "000000000000001",
            "00000000000000001",
            "12345678901234567",
            "0x00000000000001",
            "0x0000000000000001",
            " 000000000000001",
            "000000000000001 ",
            "0000000\n00000001",
            "1",
            "xyz",
            "",
        ];
        assert!(bad.iter().all(|s| parse_model_id(s).is_none()), "{bad:?}");
    }
}
