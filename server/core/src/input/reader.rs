//! The reader shared by the TOML input files — the robot file (docs/interfaces.md §1) and the task
//! file (docs/model.md §4.5): a walker over the parsed table tree that keeps the full key path of
//! every value, so each error names it (`robot.base.radius`, `installation_space[1].bodies`,
//! `trajectory.poses.P1`), and the error kinds both files share ([`InputError`]).
//!
//! Numbers are finite TOML floats or integers; values stay in the file's units (the callers
//! convert degrees). Elements of arrays and of arrays of tables are named `key[i]`.

use nalgebra::Vector3;
use toml::{Table, Value};

/// Declares an input-file error enum (`Clone, Debug, PartialEq, thiserror::Error`): the kinds
/// every TOML input shares (`Syntax`, `UnknownKey`, `WrongType`, `MissingKey`, `InvalidValue`),
/// each with one message format, followed by the file's own kinds, each `{ key, reason }` shown
/// as `key: reason`. The public form also implements `key()` (the full key path, `None` for
/// syntax errors) and `From<InputError>`, so `?` lifts reader errors; `@enum` declares the enum
/// alone (for [`InputError`] itself).
///
/// ```text
/// file_error! {
///     /// Why a robot file was rejected.
///     pub enum RobotFileError {
///         /// A parameter the structure does not leave free.
///         NotApplicable,
///     }
/// }
/// ```
macro_rules! file_error {
    (@enum $(#[$attr:meta])* $vis:vis enum $name:ident { $($(#[$own_attr:meta])* $own:ident,)* }) => {
        $(#[$attr])*
        #[derive(Clone, Debug, PartialEq, thiserror::Error)]
        $vis enum $name {
            /// The text is not valid TOML.
            #[error("TOML syntax error at line {line}, column {column}: {message}")]
            Syntax {
                /// 1-based line of the error.
                line: usize,
                /// 1-based column (characters) of the error.
                column: usize,
                /// The parser's description.
                message: String,
            },
            /// A key the file does not define.
            #[error("{key}: unknown key (allowed here: {allowed})")]
            UnknownKey {
                /// Full key path.
                key: String,
                /// The keys allowed in that table, comma-separated.
                allowed: String,
            },
            /// A value of the wrong TOML type or shape.
            #[error("{key}: expected {expected}, found {found}")]
            WrongType {
                /// Full key path.
                key: String,
                /// What the key takes.
                expected: String,
                /// What the file has.
                found: String,
            },
            /// A required key or table is absent.
            #[error("{key}: missing required key")]
            MissingKey {
                /// Full key path.
                key: String,
            },
            /// A value outside its range (negative radius, non-finite, `lower > upper`, …), not
            /// one of the allowed names, or inconsistent with other values.
            #[error("{key}: {reason}")]
            InvalidValue {
                /// Full key path.
                key: String,
                /// What is wrong.
                reason: String,
            },
            $(
                $(#[$own_attr])*
                #[error("{key}: {reason}")]
                $own {
                    /// Full key path.
                    key: String,
                    /// What is wrong.
                    reason: String,
                },
            )*
        }
    };
    ($(#[$attr:meta])* pub enum $name:ident { $($(#[$own_attr:meta])* $own:ident,)* }) => {
        $crate::input::reader::file_error! {
            @enum $(#[$attr])* pub enum $name { $($(#[$own_attr])* $own,)* }
        }

        impl $name {
            /// The full key path the error refers to (`None` for syntax errors).
            pub fn key(&self) -> Option<&str> {
                match self {
                    Self::Syntax { .. } => None,
                    Self::UnknownKey { key, .. }
                    | Self::WrongType { key, .. }
                    | Self::MissingKey { key }
                    | Self::InvalidValue { key, .. }
                    $(| Self::$own { key, .. })* => Some(key),
                }
            }
        }

        impl From<$crate::input::reader::InputError> for $name {
            fn from(e: $crate::input::reader::InputError) -> Self {
                use $crate::input::reader::InputError as E;
                match e {
                    E::Syntax { line, column, message } => Self::Syntax { line, column, message },
                    E::UnknownKey { key, allowed } => Self::UnknownKey { key, allowed },
                    E::WrongType { key, expected, found } => Self::WrongType { key, expected, found },
                    E::MissingKey { key } => Self::MissingKey { key },
                    E::InvalidValue { key, reason } => Self::InvalidValue { key, reason },
                }
            }
        }
    };
}
pub(crate) use file_error;

file_error! {
    @enum
    /// Why a TOML input was rejected: the kinds the robot file and the task file share. Every
    /// kind except [`InputError::Syntax`] carries the full key path.
    pub(crate) enum InputError {}
}

type Result<T> = std::result::Result<T, InputError>;

/// Parses TOML text into its root table; a syntax error carries the 1-based line and column
/// (characters) of the error and the parser's message on one line.
pub(crate) fn parse(text: &str) -> Result<Table> {
    text.parse().map_err(|e: toml::de::Error| {
        let offset = e.span().map_or(0, |s| s.start).min(text.len());
        let before = text.get(..offset).unwrap_or(text);
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        InputError::Syntax { line, column, message: e.message().trim().replace('\n', "; ") }
    })
}

/// A TOML table with its full key path (empty for the root table).
pub(crate) struct Section<'a> {
    /// Full key path of the table (`robot.base`, `installation_space[1]`).
    pub(crate) path: String,
    /// The table.
    pub(crate) table: &'a Table,
}

/// One TOML value with its full key path.
pub(crate) struct Field<'a> {
    /// Full key path of the value (`robot.base.position`, `reference_points.points[2]`).
    pub(crate) key: String,
    /// The value.
    pub(crate) value: &'a Value,
}

impl<'a> Section<'a> {
    /// The root table of a file.
    pub(crate) fn root(table: &'a Table) -> Self {
        Section { path: String::new(), table }
    }

    /// Full path of key `k` of this table.
    pub(crate) fn key(&self, k: &str) -> String {
        if self.path.is_empty() { k.to_string() } else { format!("{}.{k}", self.path) }
    }

    /// The raw value of `k`, if present.
    pub(crate) fn get(&self, k: &str) -> Option<&'a Value> {
        self.table.get(k)
    }

    /// The value of `k` with its key path, if present.
    pub(crate) fn field(&self, k: &str) -> Option<Field<'a>> {
        self.get(k).map(|value| Field { key: self.key(k), value })
    }

    /// The value of `k`; [`InputError::MissingKey`] if absent.
    pub(crate) fn required(&self, k: &str) -> Result<Field<'a>> {
        self.field(k).ok_or_else(|| self.missing(k))
    }

    /// Every entry of the table, in key order: the key and its value.
    pub(crate) fn fields(&self) -> impl Iterator<Item = (&'a str, Field<'a>)> {
        self.table.iter().map(|(k, value)| (k.as_str(), Field { key: self.key(k), value }))
    }

    /// [`InputError::MissingKey`] for `k`.
    pub(crate) fn missing(&self, k: &str) -> InputError {
        InputError::MissingKey { key: self.key(k) }
    }

    /// [`InputError::InvalidValue`] for `k`.
    pub(crate) fn invalid(&self, k: &str, reason: String) -> InputError {
        InputError::InvalidValue { key: self.key(k), reason }
    }

    /// Rejects the first key (in key order) not in `allowed`.
    pub(crate) fn check_keys(&self, allowed: &[&str]) -> Result<()> {
        match self.table.keys().find(|k| !allowed.contains(&k.as_str())) {
            Some(k) => Err(InputError::UnknownKey { key: self.key(k), allowed: allowed.join(", ") }),
            None => Ok(()),
        }
    }

    /// The table `k`, if present.
    pub(crate) fn table(&self, k: &str) -> Result<Option<Section<'a>>> {
        self.field(k).map(Field::table).transpose()
    }

    /// The table `k`.
    pub(crate) fn required_table(&self, k: &str) -> Result<Section<'a>> {
        self.required(k)?.table()
    }

    /// `[[k]]`: an array of tables, elements named `k[i]`; empty if absent.
    pub(crate) fn table_array(&self, k: &str) -> Result<Vec<Section<'a>>> {
        let Some(f) = self.field(k) else { return Ok(Vec::new()) };
        f.elements(&format!("an array of tables ([[{k}]])"))?.into_iter().map(Field::table).collect()
    }

    /// The string `k`, if present.
    pub(crate) fn string(&self, k: &str) -> Result<Option<&'a str>> {
        self.field(k).map(|f| f.string()).transpose()
    }

    /// The string `k`.
    pub(crate) fn required_string(&self, k: &str) -> Result<&'a str> {
        self.required(k)?.string()
    }

    /// The array of strings `k`.
    pub(crate) fn required_strings(&self, k: &str) -> Result<Vec<String>> {
        let elements = self.required(k)?.elements("an array of strings")?;
        elements.iter().map(|f| f.string().map(str::to_string)).collect()
    }

    /// The boolean `k`, if present.
    pub(crate) fn boolean(&self, k: &str) -> Result<Option<bool>> {
        self.field(k).map(|f| f.boolean()).transpose()
    }

    /// The finite number `k`, if present.
    pub(crate) fn number(&self, k: &str) -> Result<Option<f64>> {
        self.field(k).map(|f| f.number()).transpose()
    }

    /// The finite number `k`.
    pub(crate) fn required_number(&self, k: &str) -> Result<f64> {
        self.required(k)?.number()
    }

    /// The finite number `k` > 0, if present.
    pub(crate) fn positive(&self, k: &str) -> Result<Option<f64>> {
        self.field(k).map(|f| f.bounded(|x| x > 0.0, "must be positive")).transpose()
    }

    /// The finite number `k` > 0.
    pub(crate) fn required_positive(&self, k: &str) -> Result<f64> {
        self.positive(k)?.ok_or_else(|| self.missing(k))
    }

    /// The finite number `k` ≥ 0, if present.
    pub(crate) fn non_negative(&self, k: &str) -> Result<Option<f64>> {
        self.field(k).map(|f| f.bounded(|x| x >= 0.0, "must not be negative")).transpose()
    }

    /// The non-negative integer `k`, if present.
    pub(crate) fn integer(&self, k: &str) -> Result<Option<usize>> {
        self.field(k).map(|f| f.integer()).transpose()
    }

    /// The array of non-negative integers `k`.
    pub(crate) fn required_integers(&self, k: &str) -> Result<Vec<usize>> {
        self.required(k)?.elements("an array of integers")?.iter().map(Field::integer).collect()
    }

    /// The array of any length of finite numbers `k`, if present.
    pub(crate) fn number_list(&self, k: &str) -> Result<Option<Vec<f64>>> {
        let Some(f) = self.field(k) else { return Ok(None) };
        f.elements("an array of numbers")?.iter().map(Field::number).collect::<Result<_>>().map(Some)
    }

    /// The array of exactly `N` finite numbers `k`, if present ([`Field::numbers`]).
    pub(crate) fn numbers<const N: usize>(&self, k: &str) -> Result<Option<[f64; N]>> {
        self.field(k).map(|f| f.numbers()).transpose()
    }

    /// As [`Section::numbers`], but an error in one element is reported at the array
    /// ([`Field::numbers_at_array`]).
    pub(crate) fn numbers_at_array<const N: usize>(&self, k: &str) -> Result<Option<[f64; N]>> {
        self.field(k).map(|f| f.numbers_at_array()).transpose()
    }

    /// `[x, y, z]`: three finite numbers `k`, if present ([`Field::numbers`]).
    pub(crate) fn vec3(&self, k: &str) -> Result<Option<Vector3<f64>>> {
        Ok(self.numbers::<3>(k)?.map(Vector3::from))
    }
}

impl<'a> Field<'a> {
    /// [`InputError::WrongType`]: the value is not `expected`.
    pub(crate) fn wrong_type(&self, expected: &str) -> InputError {
        InputError::WrongType {
            key: self.key.clone(),
            expected: expected.to_string(),
            found: type_name(self.value).to_string(),
        }
    }

    /// [`InputError::InvalidValue`] for this value.
    pub(crate) fn invalid(&self, reason: String) -> InputError {
        InputError::InvalidValue { key: self.key.clone(), reason }
    }

    /// The value as a table.
    pub(crate) fn table(self) -> Result<Section<'a>> {
        match self.value {
            Value::Table(table) => Ok(Section { path: self.key, table }),
            _ => Err(self.wrong_type("a table")),
        }
    }

    /// The value as a string.
    pub(crate) fn string(&self) -> Result<&'a str> {
        self.value.as_str().ok_or_else(|| self.wrong_type("a string"))
    }

    /// The value as a boolean.
    pub(crate) fn boolean(&self) -> Result<bool> {
        self.value.as_bool().ok_or_else(|| self.wrong_type("a boolean"))
    }

    /// The value as a finite number (TOML float or integer).
    pub(crate) fn number(&self) -> Result<f64> {
        let x = match self.value {
            Value::Float(x) => *x,
            Value::Integer(i) => *i as f64,
            _ => return Err(self.wrong_type("a number")),
        };
        if x.is_finite() { Ok(x) } else { Err(self.invalid(format!("must be finite, got {x}"))) }
    }

    /// The value as a finite number `x` with `accept(x)`; otherwise "`requirement`, got x".
    fn bounded(self, accept: impl Fn(f64) -> bool, requirement: &str) -> Result<f64> {
        let x = self.number()?;
        if accept(x) { Ok(x) } else { Err(self.invalid(format!("{requirement}, got {x}"))) }
    }

    /// The value as a non-negative integer (a TOML integer; floats are rejected).
    pub(crate) fn integer(&self) -> Result<usize> {
        match self.value {
            Value::Integer(i) => {
                usize::try_from(*i).map_err(|_| self.invalid(format!("must be ≥ 0, got {i}")))
            }
            _ => Err(self.wrong_type("an integer")),
        }
    }

    /// The elements of an array, named `key[i]`; `expected` describes the array for the
    /// wrong-type error.
    pub(crate) fn elements(&self, expected: &str) -> Result<Vec<Field<'a>>> {
        let Value::Array(items) = self.value else { return Err(self.wrong_type(expected)) };
        Ok(items
            .iter()
            .enumerate()
            .map(|(i, value)| Field { key: format!("{}[{i}]", self.key), value })
            .collect())
    }

    /// An array of exactly `N` finite numbers. An error in one element names the element:
    /// `min[1]: expected a number, found a string`.
    pub(crate) fn numbers<const N: usize>(&self) -> Result<[f64; N]> {
        self.number_array(false)
    }

    /// As [`Field::numbers`], but an error in one element names the array and puts the index in
    /// the message: `position: expected an array of 3 numbers, found a string at index 1`,
    /// `lower: element 2 must be finite, got inf`.
    pub(crate) fn numbers_at_array<const N: usize>(&self) -> Result<[f64; N]> {
        self.number_array(true)
    }

    /// [`Field::numbers`] (`errors_at_array = false`) or [`Field::numbers_at_array`] (`true`).
    fn number_array<const N: usize>(&self, errors_at_array: bool) -> Result<[f64; N]> {
        let expected = match N {
            0 => "an empty array".to_string(),
            1 => "an array of 1 number".to_string(),
            n => format!("an array of {n} numbers"),
        };
        let elements = self.elements(&expected)?;
        if elements.len() != N {
            return Err(InputError::WrongType {
                key: self.key.clone(),
                expected,
                found: format!("an array of {} elements", elements.len()),
            });
        }
        let mut out = [0.0; N];
        for (i, (x, element)) in out.iter_mut().zip(&elements).enumerate() {
            *x = element.number().map_err(|e| match e {
                InputError::WrongType { found, .. } if errors_at_array => InputError::WrongType {
                    key: self.key.clone(),
                    expected: expected.clone(),
                    found: format!("{found} at index {i}"),
                },
                InputError::InvalidValue { reason, .. } if errors_at_array => {
                    self.invalid(format!("element {i} {reason}"))
                }
                e => e,
            })?;
        }
        Ok(out)
    }
}

/// The TOML type of a value with its article (`a string`, `an integer`).
fn type_name(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date-time",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = r#"
name = "hexa"
flag = true
count = 3
negative = -2
x = 1.5
bad = nan
v = [1, 2.5, -3]
mixed = [1, "a", 3]
huge = [1, inf, 3]
words = ["a", "b"]
[inner]
r = 0.2
[[item]]
n = 1
[[item]]
n = 2
"#;

    fn root_table() -> Table {
        parse(TEXT).unwrap()
    }

    fn wrong_type(key: &str, expected: &str, found: &str) -> InputError {
        InputError::WrongType { key: key.into(), expected: expected.into(), found: found.into() }
    }

    fn invalid(key: &str, reason: &str) -> InputError {
        InputError::InvalidValue { key: key.into(), reason: reason.into() }
    }

    #[test]
    fn syntax_errors_have_line_and_column() {
        // The unterminated string ends at the line break: column 8 in characters (10 in bytes).
        let e = parse("a = 1\nb = \"äö\nc = 2\n").unwrap_err();
        let InputError::Syntax { line, column, ref message } = e else { panic!("{e:?}") };
        assert_eq!((line, column), (2, 8), "{e}");
        assert!(!message.contains('\n') && !message.is_empty());
    }

    #[test]
    fn typed_getters_and_key_paths() {
        let table = root_table();
        let root = Section::root(&table);
        assert_eq!(root.required_string("name"), Ok("hexa"));
        assert_eq!(root.boolean("flag"), Ok(Some(true)));
        assert_eq!(root.integer("count"), Ok(Some(3)));
        assert_eq!(root.number("count"), Ok(Some(3.0)));
        assert_eq!(root.number("absent"), Ok(None));
        assert_eq!(root.vec3("v"), Ok(Some(Vector3::new(1.0, 2.5, -3.0))));
        assert_eq!(root.number_list("v"), Ok(Some(vec![1.0, 2.5, -3.0])));
        assert_eq!(root.required_strings("words"), Ok(vec!["a".to_string(), "b".to_string()]));
        let inner = root.required_table("inner").unwrap();
        assert_eq!(inner.key("r"), "inner.r");
        assert_eq!(inner.required_positive("r"), Ok(0.2));
        assert_eq!(inner.required_number("s"), Err(InputError::MissingKey { key: "inner.s".into() }));
        let items = root.table_array("item").unwrap();
        assert_eq!(items.iter().map(|s| s.path.as_str()).collect::<Vec<_>>(), ["item[0]", "item[1]"]);
        assert_eq!(items[1].integer("n"), Ok(Some(2)));
        assert!(root.table_array("absent").unwrap().is_empty());
        let names: Vec<_> = inner.fields().map(|(k, f)| (k, f.key)).collect();
        assert_eq!(names, [("r", "inner.r".to_string())]);
    }

    #[test]
    fn type_and_value_errors_name_the_key() {
        let table = root_table();
        let root = Section::root(&table);
        assert_eq!(root.number("name"), Err(wrong_type("name", "a number", "a string")));
        assert_eq!(root.integer("x"), Err(wrong_type("x", "an integer", "a float")));
        assert_eq!(root.integer("negative"), Err(invalid("negative", "must be ≥ 0, got -2")));
        assert_eq!(root.number("bad"), Err(invalid("bad", "must be finite, got NaN")));
        assert_eq!(root.positive("negative"), Err(invalid("negative", "must be positive, got -2")));
        assert_eq!(root.non_negative("negative"), Err(invalid("negative", "must not be negative, got -2")));
        assert_eq!(root.table("flag").err(), Some(wrong_type("flag", "a table", "a boolean")));
        assert_eq!(
            root.table_array("inner").err(),
            Some(wrong_type("inner", "an array of tables ([[inner]])", "a table"))
        );
        assert_eq!(root.required_strings("v"), Err(wrong_type("v[0]", "a string", "an integer")));
        let e = root.check_keys(&["name", "flag"]).unwrap_err();
        assert_eq!(e, InputError::UnknownKey { key: "bad".into(), allowed: "name, flag".into() });
        assert_eq!(e.to_string(), "bad: unknown key (allowed here: name, flag)");
    }

    #[test]
    fn number_array_element_errors() {
        let table = root_table();
        let root = Section::root(&table);
        let of3 = "an array of 3 numbers";
        assert_eq!(
            root.numbers::<2>("v"),
            Err(wrong_type("v", "an array of 2 numbers", "an array of 3 elements"))
        );
        assert_eq!(root.numbers::<3>("x"), Err(wrong_type("x", of3, "a float")));
        // Named at the element ...
        assert_eq!(root.numbers::<3>("mixed"), Err(wrong_type("mixed[1]", "a number", "a string")));
        assert_eq!(root.numbers::<3>("huge"), Err(invalid("huge[1]", "must be finite, got inf")));
        // ... or at the array, with the index in the message.
        let e = root.numbers_at_array::<3>("mixed").unwrap_err();
        assert_eq!(e, wrong_type("mixed", of3, "a string at index 1"));
        assert_eq!(e.to_string(), "mixed: expected an array of 3 numbers, found a string at index 1");
        assert_eq!(
            root.numbers_at_array::<3>("huge"),
            Err(invalid("huge", "element 1 must be finite, got inf"))
        );
        assert_eq!(root.numbers_at_array::<3>("v"), Ok(Some([1.0, 2.5, -3.0])));
    }
}
