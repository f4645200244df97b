//! The repository documents itself: every `--help` text of `prfit` cites `docs/model.md` and
//! `docs/interfaces.md` (never documents outside the repository), and every section a help text,
//! doc comment or README cites exists as a numbered heading (`## §5.2 …`) in those documents.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root (two levels above this crate).
fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The section numbers of the headings `#… §<n>[.<m>…] <title>` of one document in `docs/`.
fn sections(doc: &str) -> BTreeSet<String> {
    let path = repo_root().join("docs").join(doc);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter_map(|line| {
            let rest = line.trim_start_matches('#');
            if rest.len() == line.len() {
                return None;
            }
            let number = rest.strip_prefix(" §")?.split(' ').next()?;
            Some(number.to_owned())
        })
        .collect()
}

/// The document a citation name refers to: the model conventions or the interfaces, in the
/// repository (`docs/…`) or under the names of the original specifications, which share the
/// numbering. `None` for any other name (`schema/README.md`, "paper").
fn document_of(name: &str) -> Option<&'static str> {
    match name {
        "docs/model.md" | "SPEC.md" => Some("model.md"),
        "docs/interfaces.md" | "INTERFACES.md" => Some("interfaces.md"),
        _ => None,
    }
}

/// The citations in `text` as (document, section): each `§n` is attributed to the document named
/// last before it on the same line; `§` without a named document on its line is skipped.
fn citations(text: &str) -> Vec<(&'static str, String)> {
    const NAMES: [&str; 6] =
        ["docs/model.md", "docs/interfaces.md", "SPEC.md", "INTERFACES.md", "schema/README.md", "paper"];
    let mut out = Vec::new();
    for line in text.lines() {
        let mut doc: Option<&'static str> = None;
        let mut rest = line;
        loop {
            let next_name = NAMES.iter().filter_map(|n| rest.find(n).map(|i| (i, *n))).min();
            let next_section = rest.find('§');
            match (next_name, next_section) {
                (Some((i, name)), s) if s.is_none_or(|s| i < s) => {
                    doc = document_of(name);
                    rest = &rest[i + name.len()..];
                }
                (_, Some(s)) => {
                    rest = &rest[s + '§'.len_utf8()..];
                    let number: String =
                        rest.chars().take_while(|c| c.is_ascii_digit() || *c == '.').collect();
                    let number = number.trim_end_matches('.');
                    if let (Some(d), false) = (doc, number.is_empty()) {
                        out.push((d, number.to_owned()));
                    }
                }
                _ => break,
            }
        }
    }
    out
}

/// Citations that name a section missing from its document, as `where: document §n`.
fn dangling(text: &str, origin: &str) -> Vec<String> {
    let model = sections("model.md");
    let interfaces = sections("interfaces.md");
    citations(text)
        .into_iter()
        .filter(|(doc, n)| !if *doc == "model.md" { &model } else { &interfaces }.contains(n))
        .map(|(doc, n)| format!("{origin}: {doc} §{n}"))
        .collect()
}

fn help(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_prfit")).args(args).arg("--help").output().unwrap();
    assert!(out.status.success(), "prfit {args:?} --help failed");
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn the_documents_number_their_sections() {
    let model = sections("model.md");
    for n in [
        "0.2", "1.2", "1.6", "2.3", "3.1", "4.5", "5.2", "5.3", "5.8", "6.3", "7.2", "8.1", "9.3", "10.3",
        "11",
    ] {
        assert!(model.contains(n), "docs/model.md has no §{n}");
    }
    let interfaces = sections("interfaces.md");
    for n in 1..=6 {
        assert!(interfaces.contains(&n.to_string()), "docs/interfaces.md has no §{n}");
    }
}

#[test]
fn citations_are_attributed_to_the_document_named_before_them() {
    let text = "a (docs/model.md §5.7, §9.3) b (schema/README.md §6) c §2 (INTERFACES.md §4.)";
    assert_eq!(
        citations(text),
        [("model.md", "5.7".to_owned()), ("model.md", "9.3".to_owned()), ("interfaces.md", "4".to_owned())]
    );
    assert_eq!(dangling("docs/model.md §12.1 and docs/interfaces.md §3", "t"), ["t: model.md §12.1"]);
}

#[test]
fn help_texts_cite_the_repository_documents() {
    let cases: [&[&str]; 6] = [&[], &["robot"], &["eval"], &["layout"], &["synth"], &["bench"]];
    for args in cases {
        let text = help(args);
        for outside in ["SPEC.md", "INTERFACES.md"] {
            assert!(!text.contains(outside), "prfit {args:?} --help cites {outside}:\n{text}");
        }
        assert_eq!(dangling(&text, &format!("prfit {args:?} --help")), Vec::<String>::new());
    }
    for sub in ["robot", "eval", "layout", "synth", "bench"] {
        assert!(
            help(&[sub]).contains("docs/interfaces.md §"),
            "prfit {sub} --help cites no interface section"
        );
    }
}

/// Every citation of the conventions or interfaces in the sources, the READMEs and the C header
/// names a section of `docs/` that exists, and nothing cites a document outside the repository.
#[test]
fn every_cited_section_exists() {
    fn walk(dir: &Path, files: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if path.is_dir() {
                if !["target", ".git", "docs", "corpus", "artifacts", "node_modules"].contains(&name.as_str())
                    && !name.starts_with('.')
                {
                    walk(&path, files);
                }
            } else if [".rs", ".md", ".py", ".pyi", ".h", ".c", ".toml"].iter().any(|e| name.ends_with(e))
                // This file holds deliberately dangling examples.
                && name != "docs_citations.rs"
            {
                files.push(path);
            }
        }
    }
    let root = repo_root();
    let mut files = Vec::new();
    for top in ["server", "client", "schema", "tests", "benches"] {
        walk(&root.join(top), &mut files);
    }
    files.extend(["README.md", "ARCHITECTURE.md"].map(|f| root.join(f)));
    let (mut count, mut bad) = (0, Vec::new());
    for path in files.iter().filter(|p| p.exists()) {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        let shown = path.strip_prefix(&root).unwrap_or(path).display();
        for outside in ["SPEC.md", "INTERFACES.md"] {
            if text.contains(outside) {
                bad.push(format!("{shown}: cites {outside}, which is not in the repository"));
            }
        }
        count += citations(&text).len();
        bad.extend(dangling(&text, &path.strip_prefix(&root).unwrap_or(path).display().to_string()));
    }
    assert!(count > 100, "only {count} citations found: is the walk looking at the sources?");
    assert!(bad.is_empty(), "citations of sections that do not exist:\n{}", bad.join("\n"));
}
