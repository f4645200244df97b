//! `--name value` command lines of the driver and the worker.

use std::collections::BTreeMap;
use std::str::FromStr;

/// Options as given: name (without `--`) → value; flags have the value `""`.
pub struct Options(BTreeMap<String, String>);

impl Options {
    /// Parses `argv`: `--name value` for each of `valued`, `--name` for each of `flags`.
    pub fn parse(argv: &[String], valued: &[&str], flags: &[&str]) -> Result<Self, String> {
        let mut map = BTreeMap::new();
        let mut it = argv.iter();
        while let Some(a) = it.next() {
            let name = a.strip_prefix("--").ok_or_else(|| format!("unexpected argument `{a}`"))?;
            let value = if flags.contains(&name) {
                String::new()
            } else if valued.contains(&name) {
                it.next().ok_or_else(|| format!("--{name} needs a value"))?.clone()
            } else {
                return Err(format!("unknown option `{a}`"));
            };
            map.insert(name.to_owned(), value);
        }
        Ok(Self(map))
    }

    /// Value of `--name` parsed as `T`, or `default` when absent.
    pub fn get<T: FromStr>(&self, name: &str, default: T) -> Result<T, String> {
        match self.0.get(name) {
            None => Ok(default),
            Some(v) => v.parse().map_err(|_| format!("--{name}: `{v}` is not valid")),
        }
    }

    /// Value of the required `--name` parsed as `T`.
    pub fn require<T: FromStr>(&self, name: &str) -> Result<T, String> {
        let v = self.0.get(name).ok_or_else(|| format!("--{name} is required"))?;
        v.parse().map_err(|_| format!("--{name}: `{v}` is not valid"))
    }

    /// Whether the flag `--name` was given.
    pub fn flag(&self, name: &str) -> bool {
        self.0.contains_key(name)
    }
}
