//! The C header and the Python package spell the shared vocabulary (stage codes and names, record
//! head, wire status codes) exactly as `prfit-vocab` and `prfit-schema` define it. Reads
//! `include/prfit.h` and the Python sources as text, so it needs neither a C compiler nor a wheel.

use std::path::{Path, PathBuf};

use prfit_client::prfit_schema::{BatchStatus, RECORD_HEAD, RecordLayout, STAGE_NAMES, Stage};

fn repo_file(relative: &str) -> (PathBuf, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(relative);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    (path, text)
}

/// `(NAME, value)` of every `#define PRFIT_<prefix>NAME <integer>` of the header.
fn defines(header: &str, prefix: &str) -> Vec<(String, i64)> {
    header
        .lines()
        .filter_map(|l| l.strip_prefix("#define PRFIT_")?.strip_prefix(prefix))
        .filter_map(|rest| {
            let (name, value) = rest.split_once(' ')?;
            Some((name.to_owned(), value.trim().parse().ok()?))
        })
        .collect()
}

/// `(NAME, value)` of every `PRFIT_STATUS_NAME = <integer>,` enumerator of the header.
fn status_enumerators(header: &str) -> Vec<(String, i64)> {
    header
        .lines()
        .filter_map(|l| l.trim().strip_prefix("PRFIT_STATUS_"))
        .filter_map(|rest| {
            let (name, value) = rest.split_once(" = ")?;
            Some((name.to_owned(), value.trim_end_matches(',').parse().ok()?))
        })
        .collect()
}

#[test]
fn header_stage_constants_name_their_stage() {
    let (path, header) = repo_file("client/c/include/prfit.h");
    let stages = defines(&header, "STAGE_");
    assert!(stages.len() >= 2, "no PRFIT_STAGE_* constants in {}", path.display());
    for (name, code) in stages {
        let stage = u8::try_from(code).ok().and_then(Stage::from_code);
        assert_eq!(stage.map(Stage::name), Some(name.to_lowercase().as_str()), "PRFIT_STAGE_{name} = {code}");
    }
}

#[test]
fn header_record_indices_follow_the_record_head() {
    let (_, header) = repo_file("client/c/include/prfit.h");
    let fields = defines(&header, "RECORD_");
    assert_eq!(fields.len(), RECORD_HEAD.len() + 1, "{fields:?}");
    for (name, index) in fields {
        if name == "OBJ_NORM" {
            assert_eq!(index as usize, RecordLayout::FIXED);
        } else {
            assert_eq!(RECORD_HEAD[index as usize], name.to_lowercase(), "PRFIT_RECORD_{name}");
        }
    }
}

#[test]
fn header_statuses_mirror_the_wire_statuses() {
    let (_, header) = repo_file("client/c/include/prfit.h");
    let statuses = status_enumerators(&header);
    for s in BatchStatus::ALL {
        let upper = s.name().to_uppercase();
        assert!(
            statuses.contains(&(upper.clone(), i64::from(s.code()))),
            "PRFIT_STATUS_{upper} = {}",
            s.code()
        );
    }
    let client_side = statuses.iter().filter(|(_, code)| BatchStatus::from_code(*code as i32).is_err());
    assert!(client_side.clone().count() >= 8 && client_side.clone().all(|(_, code)| *code <= -100));
}

#[test]
fn python_stage_names_come_from_the_vocabulary() {
    // The tuple is built from the native module, which exports the schema's table.
    let (path, client) = repo_file("client/python/python/prfit/_client.py");
    let definition =
        client.lines().find(|l| l.starts_with("STAGE_NAMES")).expect("STAGE_NAMES in _client.py");
    assert_eq!(definition, "STAGE_NAMES: tuple[str, ...] = tuple(_native.STAGE_NAMES)", "{}", path.display());
    let (_, native) = repo_file("client/python/src/lib.rs");
    assert!(native.contains("PyTuple::new(py, prfit_schema::STAGE_NAMES)"), "native STAGE_NAMES");
    assert!(native.contains(r#"m.add("STAGE_NAMES", "#), "native module exports STAGE_NAMES");
    assert_eq!(STAGE_NAMES, Stage::ALL.map(Stage::name));

    // The record head length the Python code steps over.
    assert!(client.contains(&format!("\n_FIXED = {}\n", RECORD_HEAD.len())), "_FIXED in _client.py");

    // Every ``name`` (code) mention in the package names a stage by its code.
    let mut mentions = 0;
    for file in ["__init__.py", "_client.py", "adapters.py", "_native.pyi"] {
        let (_, text) = repo_file(&format!("client/python/python/prfit/{file}"));
        for (at, _) in text.match_indices("`` (") {
            let name = text[..at].rsplit_once("``").map_or("", |(_, name)| name);
            let code = text[at + 4..].split_once(')').and_then(|(code, _)| code.parse::<u8>().ok());
            if let Some(code) = code {
                assert_eq!(
                    Stage::from_code(code).map(Stage::name),
                    Some(name),
                    "{file}: ``{name}`` ({code})"
                );
                mentions += 1;
            }
        }
    }
    assert!(mentions >= 1, "the docstrings mention stage codes");
}
