//! Task-file parser (docs/model.md §4.5, `prfit_core::input::parse_task_file`) on arbitrary UTF-8.
//!
//! Invariants: never panics; a rejection that names a key path prints it as the message prefix.
#![no_main]

use libfuzzer_sys::fuzz_target;
use prfit_core::input::parse_task_file;

fuzz_target!(|text: &str| {
    if let Err(e) = parse_task_file(text) {
        let message = e.to_string();
        if let Some(key) = e.key() {
            assert!(message.starts_with(&format!("{key}: ")), "{message}");
        }
    }
});
