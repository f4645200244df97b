//! The committed C header `include/prfit.h` equals what cbindgen generates from `src/lib.rs`
//! with `cbindgen.toml`. `cargo build` never runs cbindgen (offline, deterministic builds); this
//! test catches a stale header. `PRFIT_UPDATE_HEADER=1` rewrites the header instead of failing.

use std::path::Path;

#[test]
fn committed_header_is_current() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("read cbindgen.toml");
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen failed on src/lib.rs");
    let mut generated = Vec::new();
    bindings.write(&mut generated);
    let generated = String::from_utf8(generated).expect("header is UTF-8");

    let path = dir.join("include/prfit.h");
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed == generated {
        return;
    }
    if std::env::var_os("PRFIT_UPDATE_HEADER").is_some() {
        std::fs::write(&path, &generated).expect("write include/prfit.h");
        eprintln!("rewrote {}", path.display());
        return;
    }
    let first_diff = committed
        .lines()
        .zip(generated.lines())
        .position(|(a, b)| a != b)
        .unwrap_or_else(|| committed.lines().count().min(generated.lines().count()));
    panic!(
        "{} is stale (first difference at line {}); regenerate it with \
         `PRFIT_UPDATE_HEADER=1 cargo test -p prfit-c --test header` and commit the result",
        path.display(),
        first_diff + 1
    );
}
