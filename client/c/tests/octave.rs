//! The MATLAB/Octave client (`client/matlab`) under GNU Octave against a real `prfit-server`:
//! the MEX gateway `prfit_mex.c` is built with `mkoctfile --mex` against this test's C library,
//! Octave evaluates particles through `prfit.m`, and every value it prints must equal the Rust
//! client's on the same X bit for bit; the `fminsearch` example must improve on its start and
//! report the evaluations the server counted.
//!
//! Needs `octave-cli` and `mkoctfile` on `PATH` (Debian: `octave`, `octave-dev`; `.ci/run`
//! installs them). Their absence fails the test: there is no skip.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::Duration;

mod common;
use common::{Server, artifact, compile, deps_dir, manifest_dir, service, text};
use prfit_client::Client;

/// `client/matlab` of the repository.
fn matlab_dir() -> PathBuf {
    manifest_dir().join("../matlab")
}

/// The directory holding `prfit_mex.mex`, built once per test run.
fn mex_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir =
            PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("prfit-mex-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("MEX build directory");
        let lib = artifact(&deps_dir(), "libprfit.so", "cargo test -p prfit-c");
        let mut cmd = Command::new("mkoctfile");
        // mkoctfile writes its object file into the working directory.
        cmd.current_dir(&dir)
            .env("CFLAGS", "-std=c11 -O2 -Wall -Wextra -Werror")
            .arg("--mex")
            .arg(format!("-I{}", manifest_dir().join("include").display()))
            .arg("-o")
            .arg(dir.join("prfit_mex.mex"))
            .arg(matlab_dir().join("prfit_mex.c"))
            .arg(format!("-L{}", lib.parent().unwrap().display()))
            .arg("-lprfit")
            .arg(format!("-Wl,-rpath,{}", deps_dir().display()));
        compile(cmd, "client/matlab/prfit_mex.c with mkoctfile --mex (Debian package octave-dev)");
        dir
    })
}

/// Runs `code` in `octave-cli` with the MEX file, `prfit.m` and the examples on the path.
fn octave(code: &str) -> Output {
    let path = format!(
        "addpath('{}', '{}', '{}');",
        mex_dir().display(),
        matlab_dir().display(),
        matlab_dir().join("examples").display()
    );
    Command::new("octave-cli")
        // The library of this build, not a stale copy elsewhere on the loader's path (cargo
        // puts target/<profile> there, and LD_LIBRARY_PATH outranks the MEX file's runpath).
        .env("LD_LIBRARY_PATH", deps_dir())
        .args(["--no-init-file", "--no-site-file", "--norc", "--quiet", "--no-history", "--eval"])
        .arg(format!("{path} {code}"))
        .env_remove("PRFIT_SERVICE")
        .stdin(Stdio::null())
        .output()
        .expect("cannot run octave-cli: install GNU Octave (Debian packages octave and octave-dev)")
}

/// Stdout of a successful Octave run.
fn octave_ok(code: &str) -> String {
    let out = octave(code);
    assert!(
        out.status.success(),
        "octave failed ({:?}):\n{}{}",
        out.status,
        text(&out.stdout),
        text(&out.stderr)
    );
    text(&out.stdout)
}

/// The numbers of a `key=v,v,...` token of `line`.
fn numbers(line: &str, key: &str) -> Vec<f64> {
    let token = line
        .split_whitespace()
        .find_map(|t| t.strip_prefix(key)?.strip_prefix('='))
        .unwrap_or_else(|| panic!("no {key}= in {line:?}"));
    token
        .split(',')
        .filter(|v| !v.is_empty())
        .map(|v| v.parse().unwrap_or_else(|_| panic!("{v:?}")))
        .collect()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn rust_client(server: &Server) -> Client {
    Client::builder()
        .service(server.service.clone())
        .deadline(Duration::from_secs(30))
        .connect()
        .expect("connect")
}

#[test]
fn octave_values_equal_the_rust_client() {
    let server = Server::start("octave-values");
    // Rows of mixed magnitude, one outside the bounds, one non-finite (invalid_input records).
    let rows: [[f64; 3]; 6] = [
        [0.5, -0.25, 0.125],
        [1.0 / 3.0, -0.7, 0.9],
        [0.0, 0.0, 0.0],
        [1e-300, -2.5e-7, 0.999_999_999_999],
        [-1.0, 1.0, 0.3],
        [0.1, f64::NAN, 0.2],
    ];
    let matrix = rows
        .iter()
        .map(|r| {
            r.iter()
                .map(|v| if v.is_nan() { "NaN".to_owned() } else { format!("{v:?}") })
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect::<Vec<_>>()
        .join("; ");
    let code = format!(
        "p = prfit('connect', '{service}', 30);
         m = prfit('load', p, 'null:3');
         printf('shape dim=%d width=%d n_obj=%d n_con=%d class=%s\\n', m.dim, m.record_width, m.n_objectives, m.n_constraints, class(m.id));
         [lb, ub, names] = prfit('bounds', p, m);
         printf('bounds lower=%s upper=%s\\n', strjoin(arrayfun(@(v) sprintf('%.17g', v), lb, 'UniformOutput', false), ','), strjoin(arrayfun(@(v) sprintf('%.17g', v), ub, 'UniformOutput', false), ','));
         printf('names %s | %s | %s | %s\\n', strjoin(names, ','), strjoin(m.units, ','), strjoin(m.objectives, ','), strjoin(m.constraints, ','));
         X = [{matrix}];
         r = prfit('evaluate', p, m, X);
         for i = 1:rows(X)
           printf('row %d fval=%.17g stage=%.17g mode=%.17g name=%s obj=%s phys=%s g=%s\\n', i, r.fval(i), r.stage(i), r.assembly_mode(i), r.stage_name{{i}}, ...
                  strjoin(arrayfun(@(v) sprintf('%.17g', v), r.objectives(i, :), 'UniformOutput', false), ','), ...
                  strjoin(arrayfun(@(v) sprintf('%.17g', v), r.physical(i, :), 'UniformOutput', false), ','), ...
                  strjoin(arrayfun(@(v) sprintf('%.17g', v), r.constraints(i, :), 'UniformOutput', false), ','));
         end
         printf('sizes %d %d %d %d\\n', size(r.fval, 1), size(r.objectives, 2), size(r.physical, 2), size(r.constraints, 2));
         try, prfit('evaluate', p, m, X(:, 1:2)); catch e, printf('error %s\\n', e.identifier); end
         try, prfit('load', p, 'no-such-structure:1'); catch e, printf('error %s\\n', e.identifier); end
         prfit('close', p);
         try, prfit('evaluate', p, m, X); catch e, printf('error %s\\n', e.identifier); end
         try, prfit('connect', '{absent}', 0.2); catch e, printf('error %s\\n', e.identifier); end",
        service = server.service,
        absent = service("octave-absent"),
    );
    let stdout = octave_ok(&code);
    let lines: Vec<&str> = stdout.lines().collect();
    let line = |prefix: &str| {
        *lines
            .iter()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no {prefix:?} line:\n{stdout}"))
    };
    assert_eq!(line("shape "), "shape dim=3 width=9 n_obj=2 n_con=1 class=uint64");
    assert_eq!(line("bounds "), "bounds lower=-1,-1,-1 upper=1,1,1");
    assert_eq!(line("names "), "names x0,x1,x2 | ,, | sum_sq,sum_abs | max_minus_one");
    assert_eq!(line("sizes "), "sizes 6 2 2 1");

    // The same X through the Rust client: every record entry but eval_us, bit for bit.
    let mut client = rust_client(&server);
    let model = client.load_model("null:3", "hrc", Default::default()).unwrap();
    let x: Vec<f64> = rows.iter().flatten().copied().collect();
    let want = client.evaluate(model.model_id, &x, rows.len()).unwrap();
    for i in 0..rows.len() {
        let got = line(&format!("row {} ", i + 1));
        let rec = want.record(i).unwrap();
        assert_eq!(bits(&numbers(got, "fval")), bits(&[rec.fval()]), "{got}");
        let raw = &want.records[i * 9..(i + 1) * 9];
        assert_eq!(bits(&numbers(got, "stage")), bits(&[raw[1]]), "{got}");
        assert_eq!(bits(&numbers(got, "mode")), bits(&[raw[2]]), "{got}");
        assert_eq!(bits(&numbers(got, "obj")), bits(&raw[4..6]), "{got}");
        assert_eq!(bits(&numbers(got, "phys")), bits(&raw[6..8]), "{got}");
        assert_eq!(bits(&numbers(got, "g")), bits(&raw[8..9]), "{got}");
    }
    assert!(line("row 1 ").contains("name=valid"), "{stdout}");
    assert!(line("row 6 ").contains("name=invalid_input"), "{stdout}");

    let errors: Vec<&str> = lines.iter().filter_map(|l| l.strip_prefix("error ")).collect();
    assert_eq!(
        errors,
        ["prfit:dimension_mismatch", "prfit:model_error", "prfit:usage", "prfit:no_server"],
        "{stdout}"
    );
}

#[test]
fn octave_fminsearch_example_improves_inside_the_bounds() {
    let server = Server::start("octave-fminsearch");
    let mut client = rust_client(&server);
    let before = client.stats(false).unwrap().batches;
    let stdout = octave_ok(&format!("fminsearch_example('{}', 'null:3', 120)", server.service));
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.first(), Some(&"null:3: 3 parameters (x0, x1, x2)"), "{stdout}");
    let start = lines.iter().find(|l| l.starts_with("start ")).expect("start line");
    let best_x = numbers(lines.iter().find(|l| l.starts_with("best x=")).expect("best x line"), "x");
    let last = lines.last().unwrap();

    // best fval <v> after <n> evaluations in <b> batches
    let words: Vec<&str> = last.split(' ').collect();
    assert_eq!(
        (words.len(), words[0], words[1], words[3], words[5], words[6], words[8]),
        (9, "best", "fval", "after", "evaluations", "in", "batches"),
        "{last}"
    );
    let best: f64 = words[2].parse().unwrap();
    let (n, b): (u64, u64) = (words[4].parse().unwrap(), words[7].parse().unwrap());
    assert_eq!(n, b, "fminsearch evaluates one particle per batch");
    assert!(n > 10 && n <= 2 * 120, "budget 120: {last}");
    assert_eq!(client.stats(false).unwrap().batches - before, b, "batches the server counted");

    let start_fval = numbers(start, "fval")[0];
    assert!(best < start_fval / 100.0, "no improvement: {start} -> {last}");
    assert!(best_x.iter().all(|v| (-1.0..=1.0).contains(v)), "outside the bounds: {best_x:?}");
    // The printed optimum through the Rust client gives the printed fval.
    let model = client.load_model("null:3", "hrc", Default::default()).unwrap();
    let want = client.evaluate(model.model_id, &best_x, 1).unwrap();
    assert_eq!(want.record(0).unwrap().fval().to_bits(), best.to_bits(), "{last}");
}
