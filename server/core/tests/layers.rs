//! The layering of the core (`src/lib.rs`, "Layers"): every `crate::<module>` reference in the
//! code of `src/` names a top-level module listed before the referring one in the layer list of
//! `lib.rs`'s doc comment. `fixtures` may be referenced from `#[cfg(test)]` code only; it may
//! itself use any module. Comments, doc comments and string literals are ignored; `use crate::{a,
//! b::c}` groups and `super::super::` paths that leave the top-level module count as references.
//!
//! `cargo test --release -p prfit-core --test layers -- --nocapture` prints the module graph.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// The test-data module outside the layers.
const FIXTURES: &str = "fixtures";

/// One reference from code to a top-level module.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Reference {
    /// Referenced top-level module.
    module: String,
    /// 1-based line.
    line: usize,
    /// Inside `#[cfg(test)]` code.
    test: bool,
}

/// `text` with comments and string/char literals replaced by spaces (newlines kept).
fn strip(text: &str) -> Vec<char> {
    let c: Vec<char> = text.chars().collect();
    let mut out = c.clone();
    let blank = |out: &mut Vec<char>, from: usize, to: usize| {
        for ch in &mut out[from..to] {
            if *ch != '\n' {
                *ch = ' ';
            }
        }
    };
    let mut i = 0;
    while i < c.len() {
        let next = c.get(i + 1).copied();
        if c[i] == '/' && next == Some('/') {
            let end = (i..c.len()).find(|&k| c[k] == '\n').unwrap_or(c.len());
            blank(&mut out, i, end);
            i = end;
        } else if c[i] == '/' && next == Some('*') {
            let (mut depth, mut k) = (1, i + 2);
            while k < c.len() && depth > 0 {
                if c[k] == '/' && c.get(k + 1) == Some(&'*') {
                    depth += 1;
                    k += 1;
                } else if c[k] == '*' && c.get(k + 1) == Some(&'/') {
                    depth -= 1;
                    k += 1;
                }
                k += 1;
            }
            blank(&mut out, i, k);
            i = k;
        } else if c[i] == 'r'
            && matches!(next, Some('"') | Some('#'))
            && !ident_char(c.get(i.wrapping_sub(1)))
        {
            let hashes = (i + 1..c.len()).take_while(|&k| c[k] == '#').count();
            if c.get(i + 1 + hashes) != Some(&'"') {
                i += 1;
                continue;
            }
            let close: Vec<char> = std::iter::once('"').chain(std::iter::repeat_n('#', hashes)).collect();
            let start = i + 2 + hashes;
            let end =
                (start..c.len()).find(|&k| c[k..].starts_with(&close)).map_or(c.len(), |k| k + close.len());
            blank(&mut out, i, end);
            i = end;
        } else if c[i] == '"' {
            let mut k = i + 1;
            while k < c.len() && c[k] != '"' {
                k += if c[k] == '\\' { 2 } else { 1 };
            }
            blank(&mut out, i, (k + 1).min(c.len()));
            i = k + 1;
        } else if c[i] == '\'' {
            // A char literal ('x', '\n', '\u{..}'); otherwise a lifetime.
            let end = if next == Some('\\') {
                (i + 3..c.len()).find(|&k| c[k] == '\'').map(|k| k + 1)
            } else if c.get(i + 2) == Some(&'\'') {
                Some(i + 3)
            } else {
                None
            };
            match end {
                Some(end) => {
                    blank(&mut out, i, end);
                    i = end;
                }
                None => i += 1,
            }
        } else {
            i += 1;
        }
    }
    out
}

fn ident_char(c: Option<&char>) -> bool {
    c.is_some_and(|c| c.is_alphanumeric() || *c == '_')
}

/// The identifier starting at `i` (after whitespace) and the index after it.
fn ident(c: &[char], mut i: usize) -> (String, usize) {
    while i < c.len() && c[i].is_whitespace() {
        i += 1;
    }
    let start = i;
    while ident_char(c.get(i)) {
        i += 1;
    }
    (c[start..i].iter().collect(), i)
}

/// Skips whitespace and `::` at `i`; whether `::` was there.
fn path_sep(c: &[char], mut i: usize) -> Option<usize> {
    while i < c.len() && c[i].is_whitespace() {
        i += 1;
    }
    (c.get(i) == Some(&':') && c.get(i + 1) == Some(&':')).then_some(i + 2)
}

/// First identifiers of the top-level items of the group `{…}` opening at `i`.
fn group_heads(c: &[char], i: usize) -> Vec<String> {
    let mut heads = Vec::new();
    let (mut depth, mut k, mut expect) = (0usize, i, true);
    while k < c.len() {
        match c[k] {
            '{' => {
                depth += 1;
                if depth == 1 {
                    expect = true;
                }
            }
            '}' => {
                depth -= 1;
                if depth == 0 {
                    break;
                }
            }
            ',' if depth == 1 => expect = true,
            ch if depth == 1 && expect && (ch.is_alphabetic() || ch == '_') => {
                let (name, end) = ident(c, k);
                heads.push(name);
                expect = false;
                k = end;
                continue;
            }
            _ => {}
        }
        k += 1;
    }
    heads
}

/// Byte ranges (in chars) of `#[cfg(test)]` items and of the bodies of inline `mod` blocks.
struct Regions {
    /// `#[cfg(test)]` items: `[start, end)`.
    test: Vec<(usize, usize)>,
    /// Inline module bodies: `[open brace, close brace]`.
    modules: Vec<(usize, usize)>,
}

fn matching_brace(c: &[char], open: usize) -> usize {
    let mut depth = 0;
    for (k, ch) in c.iter().enumerate().skip(open) {
        match ch {
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return k;
                }
            }
            _ => {}
        }
    }
    c.len()
}

/// The end of the item starting at `i`: its first `;` or its first `{…}` block.
fn item_end(c: &[char], i: usize) -> usize {
    match (i..c.len()).find(|&k| c[k] == ';' || c[k] == '{') {
        Some(k) if c[k] == '{' => matching_brace(c, k) + 1,
        Some(k) => k + 1,
        None => c.len(),
    }
}

fn regions(c: &[char]) -> Regions {
    let text: String = c.iter().collect();
    let squeezed =
        |from: usize| -> String { c[from..].iter().filter(|ch| !ch.is_whitespace()).take(12).collect() };
    let mut test = Vec::new();
    let mut modules = Vec::new();
    for (k, _) in text.char_indices().filter(|&(_, ch)| ch == '#') {
        // `char_indices` gives byte offsets; the stripped text maps one char to one position.
        let at = text[..k].chars().count();
        if squeezed(at) == "#[cfg(test)]" {
            let close = (at..c.len()).find(|&j| c[j] == ']').unwrap_or(c.len());
            test.push((at, item_end(c, close + 1)));
        }
    }
    let mut i = 0;
    while i + 3 < c.len() {
        if c[i..].starts_with(&['m', 'o', 'd'])
            && !ident_char(c.get(i.wrapping_sub(1)))
            && !ident_char(c.get(i + 3))
        {
            let (_, end) = ident(c, i + 3);
            let mut j = end;
            while j < c.len() && c[j].is_whitespace() {
                j += 1;
            }
            if c.get(j) == Some(&'{') {
                modules.push((j, matching_brace(c, j)));
            }
        }
        i += 1;
    }
    Regions { test, modules }
}

/// The module path of a file below `src/` (`kinematics/assembly.rs` → `[kinematics, assembly]`).
fn file_module_path(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    let last = parts.pop().unwrap_or_default();
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" {
        parts.push(stem.to_string());
    }
    parts
}

/// Every reference to another top-level module in `text`, the code of the file at module path
/// `path` (whole file test code if `file_is_test`).
fn references(text: &str, path: &[String], file_is_test: bool) -> Vec<Reference> {
    let c = strip(text);
    let reg = regions(&c);
    let line_of = |i: usize| 1 + c[..i].iter().filter(|&&ch| ch == '\n').count();
    let in_test = |i: usize| file_is_test || reg.test.iter().any(|&(a, b)| a <= i && i < b);
    let inline_depth = |i: usize| reg.modules.iter().filter(|&&(a, b)| a < i && i < b).count();
    let mut out = Vec::new();
    let mut push = |names: Vec<String>, at: usize| {
        for module in names {
            if !module.is_empty() && module != "self" && module != "super" {
                out.push(Reference { module, line: line_of(at), test: in_test(at) });
            }
        }
    };
    let mut i = 0;
    while i < c.len() {
        let starts = |w: &str| c[i..].starts_with(&w.chars().collect::<Vec<_>>());
        let boundary = !ident_char(c.get(i.wrapping_sub(1)));
        if boundary && starts("crate") && !ident_char(c.get(i + 5)) {
            if let Some(after) = path_sep(&c, i + 5) {
                push(heads_at(&c, after), i);
            }
            i += 5;
        } else if boundary
            && starts("super")
            && !ident_char(c.get(i + 5))
            && c.get(i.wrapping_sub(1)) != Some(&':')
        {
            // `super::super::…`: count the steps, then see whether they leave the top-level module.
            let (mut steps, mut j) = (0usize, i);
            loop {
                let (word, end) = ident(&c, j);
                if word != "super" {
                    break;
                }
                steps += 1;
                match path_sep(&c, end) {
                    Some(next) => j = next,
                    None => break,
                }
            }
            if steps >= path.len() + inline_depth(i) && steps > 0 {
                push(heads_at(&c, j), i);
            }
            i = j.max(i + 5);
        } else {
            i += 1;
        }
    }
    out
}

/// The module name(s) at `i`: one identifier or the heads of a `{…}` group.
fn heads_at(c: &[char], mut i: usize) -> Vec<String> {
    while i < c.len() && c[i].is_whitespace() {
        i += 1;
    }
    if c.get(i) == Some(&'{') { group_heads(c, i) } else { vec![ident(c, i).0] }
}

/// The layer order of `lib.rs`'s doc comment: lines `//! N. [`module`] — …`.
fn layer_order(lib: &str) -> Vec<String> {
    lib.lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .filter_map(|l| {
            let l = l.trim_start();
            let rest = l.trim_start_matches(|ch: char| ch.is_ascii_digit());
            (rest.len() < l.len())
                .then_some(rest)?
                .strip_prefix(". [`")?
                .split("`]")
                .next()
                .map(str::to_string)
        })
        .collect()
}

/// Top-level modules declared in `lib.rs`.
fn declared_modules(lib: &str) -> Vec<String> {
    let c = strip(lib);
    let code: String = c.iter().collect();
    code.lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod ").or_else(|| l.trim().strip_prefix("mod ")))
        .map(|l| l.trim_end_matches(';').trim().to_string())
        .collect()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> =
        fs::read_dir(dir).expect("read src dir").map(|e| e.expect("entry").path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// Files declared as `#[cfg(test)] mod name;` (module paths).
fn test_only_files(files: &[(Vec<String>, String)]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for (path, text) in files {
        let c = strip(text);
        for (a, b) in regions(&c).test {
            let item: String = c[a..b].iter().collect();
            let item = item.split_once(']').map_or("", |(_, r)| r).trim();
            let decl = item.strip_prefix("pub(crate) ").or(item.strip_prefix("pub ")).unwrap_or(item);
            if let Some(name) = decl.strip_prefix("mod ").and_then(|n| n.trim().strip_suffix(';')) {
                let mut p = path.clone();
                p.push(name.trim().to_string());
                out.push(p);
            }
        }
    }
    out
}

#[test]
fn no_module_uses_a_layer_above_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let lib = fs::read_to_string(src.join("lib.rs")).expect("read lib.rs");
    let order = layer_order(&lib);
    let mut declared = declared_modules(&lib);
    declared.retain(|m| m != FIXTURES);
    let mut listed = order.clone();
    listed.sort();
    declared.sort();
    assert_eq!(listed, declared, "the layer list of lib.rs names every top-level module once");

    let mut paths = Vec::new();
    rust_files(&src, &mut paths);
    let files: Vec<(Vec<String>, String)> = paths
        .iter()
        .map(|p| {
            (file_module_path(p.strip_prefix(&src).unwrap()), fs::read_to_string(p).expect("read source"))
        })
        .collect();
    let test_files = test_only_files(&files);
    let rank = |m: &str| order.iter().position(|o| o == m);

    let mut graph: BTreeMap<(usize, usize), usize> = BTreeMap::new();
    let mut violations = Vec::new();
    for ((path, text), file) in files.iter().zip(&paths) {
        let Some(top) = path.first() else { continue };
        let is_test = test_files.iter().any(|t| path.starts_with(t));
        for r in references(text, path, is_test) {
            if &r.module == top || (rank(&r.module).is_none() && r.module != FIXTURES) {
                continue;
            }
            let rel = file.strip_prefix(&src).unwrap().display();
            let (from, to) = (rank(top), rank(&r.module));
            if r.module == FIXTURES {
                if !r.test && top != FIXTURES {
                    violations
                        .push(format!("src/{rel}:{}: `{top}` uses `fixtures` outside #[cfg(test)]", r.line));
                }
                continue;
            }
            let (Some(from), Some(to)) = (from, to) else { continue };
            *graph.entry((from, to)).or_default() += 1;
            if to >= from {
                violations
                    .push(format!("src/{rel}:{}: `{top}` uses `{}`, a layer above it", r.line, r.module));
            }
        }
    }
    println!("module graph of prfit-core (layer: module -> modules it uses, references):");
    for (k, m) in order.iter().enumerate() {
        let uses: Vec<String> = graph
            .iter()
            .filter(|((f, _), _)| *f == k)
            .map(|((_, t), n)| format!("{} ({n})", order[*t]))
            .collect();
        println!("{:>2}. {m} -> {}", k + 1, if uses.is_empty() { "-".to_string() } else { uses.join(", ") });
    }
    assert!(violations.is_empty(), "upward references:\n{}", violations.join("\n"));
}

#[test]
fn references_are_found_in_code_only() {
    let text = r##"
//! Uses [`crate::doc`] in a doc comment only.
use crate::{alpha, beta::{X, Y}, self};
use crate::gamma::Z; // crate::comment
/* crate::block /* nested crate::inner */ */
const S: &str = "crate::string";
const R: &str = r#"crate::raw"#;
fn f<'a>(c: char) -> bool { c == '"' || super::super::delta::g() }
#[cfg(test)]
mod tests {
    use crate::fixtures::robots;
    use super::super::super::epsilon;
}
"##;
    let path = vec!["top".to_string(), "file".to_string()];
    let found: Vec<(String, usize, bool)> =
        references(text, &path, false).into_iter().map(|r| (r.module, r.line, r.test)).collect();
    let expect = [
        ("alpha", 3, false),
        ("beta", 3, false),
        ("gamma", 4, false),
        ("delta", 8, false),
        ("fixtures", 11, true),
        ("epsilon", 12, true),
    ];
    let expect: Vec<(String, usize, bool)> = expect.iter().map(|&(m, l, t)| (m.to_string(), l, t)).collect();
    assert_eq!(found, expect);
    let lib = "//! 1. [`math`] — a.\n//! 2. [`robot`] — b\n//!    continued.\n//! `fixtures` — not a layer.\npub mod math;\npub mod robot;\n";
    assert_eq!(layer_order(lib), ["math", "robot"]);
    assert_eq!(declared_modules(lib), ["math", "robot"]);
}
