//! End-to-end tests of the C ABI (docs/model.md §9.5): `examples/evaluate.c` is compiled with the
//! system C compiler (`$CC`, default `cc`) against the built library, shared and static, and run
//! against a real `prfit-server`; the printed records must equal the `null:<d>` formula bit for
//! bit. The FFI error paths are exercised against the same kind of server from Rust.
//!
//! The server binary is taken from this test's target directory (`target/<profile>/prfit-server`).
//! `cargo test --workspace` builds it (the server's own integration tests need it); when running
//! only this crate, build it first with the same profile (`cargo build -p prfit-server`).
//!
//! Calling the C ABI from Rust needs `unsafe`; each block states its pointer contract.
#![allow(unsafe_code)]

use std::ffi::{CStr, CString, c_char};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::ptr;
use std::sync::OnceLock;

mod common;
use common::{Server, artifact, c_compiler, compile, deps_dir, manifest_dir, service, text};

use prfit::{
    PrfitName, PrfitStatus, prfit_client_free, prfit_client_new, prfit_evaluate, prfit_last_error,
    prfit_last_status, prfit_load_model, prfit_model_bounds, prfit_model_name, prfit_model_shape, prfit_poll,
    prfit_submit,
};
use prfit_client::prfit_schema::RecordLayout;

/// How the example is linked against the library.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Link {
    Shared,
    Static,
}

/// The example compiled (once per test run) with `-Werror`, linked as `link`.
fn example(link: Link) -> &'static Path {
    static SHARED: OnceLock<PathBuf> = OnceLock::new();
    static STATIC: OnceLock<PathBuf> = OnceLock::new();
    let cell = if link == Link::Shared { &SHARED } else { &STATIC };
    cell.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
        let exe = dir.join(format!("prfit-c-evaluate-{link:?}-{}", std::process::id()).to_lowercase());
        let mut cmd = Command::new(c_compiler());
        cmd.args(["-std=c11", "-Wall", "-Wextra", "-Wconversion", "-pedantic", "-Werror"])
            .arg("-I")
            .arg(manifest_dir().join("include"))
            .arg(manifest_dir().join("examples/evaluate.c"))
            .arg("-o")
            .arg(&exe);
        match link {
            Link::Shared => {
                let lib = artifact(&deps_dir(), "libprfit.so", "cargo test -p prfit-c");
                cmd.arg(&lib).arg(format!("-Wl,-rpath,{}", deps_dir().display())).arg("-lm");
            }
            Link::Static => {
                // The native libraries documented in prfit.h (`--print native-static-libs`).
                let lib = artifact(&deps_dir(), "libprfit.a", "cargo test -p prfit-c");
                cmd.arg(&lib).args(["-lgcc_s", "-lutil", "-lrt", "-lpthread", "-lm", "-ldl", "-lc"]);
            }
        }
        compile(cmd, &format!("examples/evaluate.c ({link:?})"));
        exe
    })
}

/// Runs the example with `args`, optional stdin text and extra environment.
fn run_example(exe: &Path, args: &[&str], stdin: Option<&str>, env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(exe);
    cmd.args(args)
        .env_remove("PRFIT_SERVICE")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().expect("spawn the example");
    let mut pipe = child.stdin.take().unwrap();
    if let Some(text) = stdin {
        pipe.write_all(text.as_bytes()).unwrap();
    }
    drop(pipe);
    child.wait_with_output().unwrap()
}

/// One printed result line of the example.
#[derive(Debug, PartialEq)]
struct Line {
    index: usize,
    fval: f64,
    stage: String,
    mode: f64,
    obj_norm: Vec<f64>,
    obj_phys: Vec<f64>,
    g: Vec<f64>,
}

fn parse_line(line: &str) -> Line {
    let mut tokens = line.split_whitespace();
    let index = tokens.next().unwrap().parse().unwrap();
    let mut field = |key: &str| {
        let t = tokens.next().unwrap_or_else(|| panic!("missing {key} in {line:?}"));
        t.strip_prefix(key)
            .and_then(|t| t.strip_prefix('='))
            .unwrap_or_else(|| panic!("{key} in {line:?}"))
            .to_owned()
    };
    let num = |s: &str| s.parse::<f64>().unwrap_or_else(|_| panic!("number {s:?}"));
    let list = |s: String| s.split(',').map(num).collect::<Vec<_>>();
    let fval = num(&field("fval"));
    let stage = field("stage");
    let mode = num(&field("mode"));
    let (obj_norm, obj_phys, g) = (list(field("obj_norm")), list(field("obj_phys")), list(field("g")));
    Line { index, fval, stage, mode, obj_norm, obj_phys, g }
}

/// The `null:<d>` record of `row` (docs/model.md §9.3), as the server computes it.
fn null_line(index: usize, row: &[f64]) -> Line {
    let r = prfit_server::NullModel::record(row);
    Line {
        index,
        fval: r[RecordLayout::FVAL],
        stage: "0:valid".to_owned(),
        mode: r[RecordLayout::ASSEMBLY_MODE],
        obj_norm: r[4..6].to_vec(),
        obj_phys: r[6..8].to_vec(),
        g: r[8..].to_vec(),
    }
}

/// Bitwise comparison of the example's output with the formula.
fn assert_null_output(out: &Output, rows: &[Vec<f64>]) {
    assert!(out.status.success(), "example failed: {:?}\n{}", out.status, text(&out.stderr));
    let stdout = text(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), rows.len(), "one line per particle:\n{stdout}");
    for (i, (line, row)) in lines.iter().zip(rows).enumerate() {
        let got = parse_line(line);
        let want = null_line(i, row);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(got.index, want.index);
        assert_eq!(got.stage, want.stage, "{line}");
        assert_eq!(got.fval.to_bits(), want.fval.to_bits(), "fval of {line}");
        assert_eq!(got.mode.to_bits(), want.mode.to_bits(), "mode of {line}");
        assert_eq!(bits(&got.obj_norm), bits(&want.obj_norm), "obj_norm of {line}");
        assert_eq!(bits(&got.obj_phys), bits(&want.obj_phys), "obj_phys of {line}");
        assert_eq!(bits(&got.g), bits(&want.g), "g of {line}");
    }
}

fn rows() -> Vec<Vec<f64>> {
    vec![
        vec![0.5, -0.25, 0.125],
        vec![1.0 / 3.0, -0.7, 0.9],
        vec![0.0, 0.0, 0.0],
        vec![-1.0, 1.0, 0.3],
        vec![1e-300, -2.5e-7, 0.999_999_999_999],
    ]
}

/// `Debug` of f64 is the shortest exactly round-tripping decimal, which `strtod` reads back.
fn csv(row: &[f64]) -> String {
    row.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",")
}

#[test]
fn example_output_equals_the_null_formula() {
    let server = Server::start("formula");
    let rows = rows();
    for link in [Link::Shared, Link::Static] {
        let exe = example(link);
        // Particles as arguments.
        let args_rows: Vec<String> = rows.iter().map(|r| csv(r)).collect();
        let mut args = vec!["-s", &server.service, "-d", "30", "null:3"];
        args.extend(args_rows.iter().map(String::as_str));
        assert_null_output(&run_example(exe, &args, None, &[]), &rows);

        // Particles on stdin: comments, empty lines, blanks and commas mixed; service from the
        // environment (NULL service in prfit_client_new).
        let mut input = String::from("# x0 x1 x2\n\n");
        for r in &rows {
            input.push_str(&format!("{:?} , {:?}\t{:?}\n", r[0], r[1], r[2]));
        }
        let out =
            run_example(exe, &["-d", "30", "null:3"], Some(&input), &[("PRFIT_SERVICE", &server.service)]);
        assert_null_output(&out, &rows);
    }
}

#[test]
fn example_reports_failures_with_status_names() {
    let server = Server::start("failures");
    let exe = example(Link::Shared);
    let s = server.service.as_str();

    let out = run_example(exe, &["-s", s, "-d", "30", "no-such-structure:1", "0.5"], None, &[]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("load_model failed: model_error (-10)"), "{}", text(&out.stderr));

    let out = run_example(exe, &["-s", s, "-d", "30", "null:3", "0.5,0.5"], None, &[]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("null:3 has dimension 3"), "{}", text(&out.stderr));

    let out = run_example(exe, &["-s", s, "null:2"], Some("0.1 0.2\n0.3\n"), &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("stdin line 2: 1 values"), "{}", text(&out.stderr));

    let out = run_example(exe, &["-s", s, "null:2", "0.1,abc"], None, &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("invalid number"), "{}", text(&out.stderr));

    let absent = service("absent");
    let out = run_example(exe, &["-s", &absent, "-d", "0.2", "null:2", "0.1,0.2"], None, &[]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("connect failed: no_server (-102)"), "{}", text(&out.stderr));
    assert!(out.stdout.is_empty());
}

/// `key=value` of a search output line, by key.
fn value<'a>(line: &'a str, key: &str) -> &'a str {
    line.split_whitespace()
        .find_map(|t| t.strip_prefix(key)?.strip_prefix('='))
        .unwrap_or_else(|| panic!("no {key}= in {line:?}"))
}

#[test]
fn example_searches_inside_the_bounds_it_read() {
    let server = Server::start("search");
    let exe = example(Link::Shared);
    let s = server.service.as_str();
    let out = run_example(exe, &["-s", s, "-d", "30", "-r", "150", "-S", "7", "null:3"], None, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    // The layout of null:3 (docs/model.md §9.3): x0..x2 in [-1, 1], two objectives, one constraint.
    let layout = [
        "parameter 0 name=x0 lower=-1 upper=1 unit=",
        "parameter 1 name=x1 lower=-1 upper=1 unit=",
        "parameter 2 name=x2 lower=-1 upper=1 unit=",
        "objective 0 name=sum_sq unit=",
        "objective 1 name=sum_abs unit=",
        "constraint 0 name=max_minus_one unit=",
    ];
    assert_eq!(&lines[..layout.len()], &layout, "{stdout}");
    assert_eq!(lines.len(), layout.len() + 2, "{stdout}");
    assert_eq!(lines[layout.len() + 1], "searched 150 particles in 3 batches");

    let best = lines[layout.len()];
    assert!(best.starts_with("best "), "{best}");
    let x: Vec<f64> = value(best, "x").split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(x.len(), 3);
    assert!(x.iter().all(|v| (-1.0..=1.0).contains(v)), "outside the bounds: {best}");
    let fval: f64 = value(best, "fval").parse().unwrap();
    let want = prfit_server::NullModel::record(&x)[RecordLayout::FVAL];
    assert_eq!(fval.to_bits(), want.to_bits(), "fval of the printed x: {best}");
    assert_eq!(value(best, "stage"), "0:valid");
    // 150 uniform draws in the cube: the best of them lies well inside the unit ball.
    assert!(fval < 0.5, "{best}");

    // Seeded: the same seed repeats the output, another seed gives another search.
    let again = run_example(exe, &["-s", s, "-d", "30", "-r", "150", "-S", "7", "null:3"], None, &[]);
    assert_eq!(text(&again.stdout), stdout);
    let other = run_example(exe, &["-s", s, "-d", "30", "-r", "150", "-S", "8", "null:3"], None, &[]);
    assert!(other.status.success());
    assert_ne!(text(&other.stdout).lines().nth(layout.len()), Some(best));

    // Usage errors.
    let out = run_example(exe, &["-s", s, "-r", "0", "null:3"], None, &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("invalid -r \"0\""), "{}", text(&out.stderr));
    let out = run_example(exe, &["-s", s, "-r", "5", "null:3", "0.1,0.2,0.3"], None, &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("-r takes no particles"), "{}", text(&out.stderr));
}

/// The layout text of `kind` at `index`, or the failing status.
///
/// # Safety
/// `c` is a live handle used by this thread only.
unsafe fn model_name(
    c: *mut prfit::PrfitClient,
    id: u64,
    kind: PrfitName,
    index: u32,
) -> Result<&'static str, i32> {
    let mut p: *const c_char = ptr::null();
    // SAFETY: `p` is a live local; `c` by the caller's contract.
    let s = unsafe { prfit_model_name(c, id, kind as i32, index, &mut p) };
    if s != 0 {
        assert!(p.is_null(), "nothing written on failure");
        return Err(s);
    }
    // SAFETY: on success `p` points to a NUL-terminated string the handle owns; the tests free
    // their handle only after the last use of the returned text.
    Ok(unsafe { CStr::from_ptr(p) }.to_str().unwrap())
}

#[test]
fn ffi_layout_queries() {
    let server = Server::start("layout");
    let service = CString::new(server.service.clone()).unwrap();
    let code = |s: PrfitStatus| s.code();
    // SAFETY: every pointer below is NULL or points to a live local of sufficient size, and the
    // handle is used by this thread only and freed once, after the last use of its strings.
    unsafe {
        let c = prfit_client_new(service.as_ptr(), 30.0);
        assert!(!c.is_null(), "connect: {}", last_error());
        let mut id = 0u64;
        let s = prfit_load_model(
            c,
            c"null:3".as_ptr(),
            ptr::null(),
            &mut id,
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
        );
        assert_eq!(s, 0, "{}", last_error());

        let (mut dim, mut width, mut n_obj, mut n_con) = (0u32, 0u32, 0u32, 0u32);
        let s = prfit_model_shape(c, id, &mut dim, &mut width, &mut n_obj, &mut n_con);
        assert_eq!((s, dim, width, n_obj, n_con), (0, 3, 9, 2, 1));
        let s = prfit_model_shape(c, id, ptr::null_mut(), ptr::null_mut(), &mut n_obj, ptr::null_mut());
        assert_eq!((s, n_obj), (0, 2), "optional outputs may be NULL");

        // Bounds: exactly dim entries written, either buffer optional.
        let (mut lower, mut upper) = ([7.0; 5], [7.0; 5]);
        let s = prfit_model_bounds(c, id, lower.as_mut_ptr(), upper.as_mut_ptr(), lower.len());
        assert_eq!(s, 0, "{}", last_error());
        assert_eq!((lower, upper), ([-1.0, -1.0, -1.0, 7.0, 7.0], [1.0, 1.0, 1.0, 7.0, 7.0]));
        let mut only_upper = [0.0; 3];
        assert_eq!(prfit_model_bounds(c, id, ptr::null_mut(), only_upper.as_mut_ptr(), 3), 0);
        assert_eq!(only_upper, [1.0; 3]);
        let mut short = [7.0; 2];
        let s = prfit_model_bounds(c, id, short.as_mut_ptr(), ptr::null_mut(), short.len());
        assert_eq!(s, code(PrfitStatus::BufferTooSmall));
        assert!(last_error().contains("dimension 3"), "{}", last_error());
        assert_eq!(short, [7.0; 2], "nothing written on failure");
        let s = prfit_model_bounds(c, id, ptr::null_mut(), ptr::null_mut(), 3);
        assert_eq!(
            (s, last_error().as_str()),
            (code(PrfitStatus::InvalidArgument), "lower and upper are NULL")
        );
        let mut both = [0.0; 4];
        let s = prfit_model_bounds(c, id, both.as_mut_ptr(), both.as_mut_ptr().add(1), 3);
        assert_eq!(
            (s, last_error().as_str()),
            (code(PrfitStatus::InvalidArgument), "lower and upper overlap")
        );

        // Names and units in record order.
        let names = |kind, n| (0..n).map(|i| model_name(c, id, kind, i).unwrap()).collect::<Vec<_>>();
        assert_eq!(names(PrfitName::Parameter, 3), ["x0", "x1", "x2"]);
        assert_eq!(names(PrfitName::ParameterUnit, 3), ["", "", ""]);
        assert_eq!(names(PrfitName::Objective, 2), ["sum_sq", "sum_abs"]);
        assert_eq!(names(PrfitName::ObjectiveUnit, 2), ["", ""]);
        assert_eq!(names(PrfitName::Constraint, 1), ["max_minus_one"]);
        assert_eq!(names(PrfitName::ConstraintUnit, 1), [""]);
        assert_eq!(model_name(c, id, PrfitName::Parameter, 3), Err(code(PrfitStatus::InvalidArgument)));
        assert!(last_error().contains("index 3 out of range"), "{}", last_error());
        assert_eq!(model_name(c, id, PrfitName::Constraint, 1), Err(code(PrfitStatus::InvalidArgument)));
        let mut p: *const c_char = ptr::null();
        assert_eq!(prfit_model_name(c, id, 6, 0, &mut p), code(PrfitStatus::InvalidArgument));
        assert_eq!(last_error(), "unknown name kind 6");
        assert_eq!(prfit_model_name(c, id, -1, 0, &mut p), code(PrfitStatus::InvalidArgument));
        assert!(p.is_null());
        assert_eq!(prfit_model_name(c, id, 0, 0, ptr::null_mut()), code(PrfitStatus::InvalidArgument));

        // Strings stay valid and unchanged when the model is loaded again.
        let first = model_name(c, id, PrfitName::Objective, 1).unwrap();
        let s = prfit_load_model(
            c,
            c"null:3".as_ptr(),
            c"hrc".as_ptr(),
            &mut id,
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
        );
        assert_eq!(s, 0);
        let again = model_name(c, id, PrfitName::Objective, 1).unwrap();
        assert_eq!(first.as_ptr(), again.as_ptr(), "same storage");
        assert_eq!(first, "sum_abs");

        // A model this handle did not load, and a NULL handle.
        let other = id ^ 1;
        assert_eq!(model_name(c, other, PrfitName::Parameter, 0), Err(code(PrfitStatus::UnknownModel)));
        assert!(last_error().contains("not loaded through this handle"), "{}", last_error());
        let s = prfit_model_shape(c, other, &mut dim, ptr::null_mut(), ptr::null_mut(), ptr::null_mut());
        assert_eq!(s, code(PrfitStatus::UnknownModel));
        let s = prfit_model_bounds(c, other, lower.as_mut_ptr(), ptr::null_mut(), 5);
        assert_eq!(s, code(PrfitStatus::UnknownModel));
        let s = prfit_model_shape(
            ptr::null_mut(),
            id,
            &mut dim,
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
        );
        assert_eq!((s, last_error().as_str()), (code(PrfitStatus::InvalidArgument), "client is NULL"));
        prfit_client_free(c);
    }
}

#[test]
fn ffi_two_batches_in_flight() {
    let server = Server::start("submit");
    let service = CString::new(server.service.clone()).unwrap();
    let code = |s: PrfitStatus| s.code();
    // SAFETY: every pointer below points to a live local of sufficient size, and the handle is
    // used by this thread only and freed once.
    unsafe {
        let c = prfit_client_new(service.as_ptr(), 30.0);
        assert!(!c.is_null(), "connect: {}", last_error());
        let mut id = 0u64;
        let (n0, n1, n2, n3) = (ptr::null_mut(), ptr::null_mut(), ptr::null_mut(), ptr::null_mut());
        assert_eq!(prfit_load_model(c, c"null:3".as_ptr(), ptr::null(), &mut id, n0, n1, n2, n3), 0);
        let (xa, xb): (Vec<f64>, Vec<f64>) =
            ((0..300).map(|i| (i as f64 * 0.37).sin()).collect(), (0..6).map(|i| i as f64 * 0.1).collect());
        let (mut ta, mut tb, mut tc) = (0u64, 0u64, 0u64);
        assert_eq!(prfit_submit(c, id, xa.as_ptr(), 100, 3, &mut ta), 0, "{}", last_error());
        assert_eq!(prfit_submit(c, id, xb.as_ptr(), 2, 3, &mut tb), 0, "{}", last_error());
        assert_ne!(ta, tb);
        assert_eq!(prfit_submit(c, id, xb.as_ptr(), 2, 3, &mut tc), code(PrfitStatus::InvalidArgument));
        assert!(last_error().contains("in flight"), "{}", last_error());

        // Too small a buffer leaves the batch in flight; then collect the second batch first.
        let (mut out_a, mut out_b) = (vec![-7.0; 100 * 9], vec![-7.0; 2 * 9 + 1]);
        let mut ready = -1;
        let s = prfit_poll(c, tb, 0.0, out_b.as_mut_ptr(), 17, &mut ready);
        assert_eq!((s, ready), (code(PrfitStatus::BufferTooSmall), -1));
        for (ticket, out) in [(tb, &mut out_b), (ta, &mut out_a)] {
            let mut ready = 0;
            while ready == 0 {
                let s = prfit_poll(c, ticket, 5.0, out.as_mut_ptr(), out.len(), &mut ready);
                assert_eq!(s, 0, "{}", last_error());
            }
            assert_eq!(ready, 1);
        }
        for (x, out) in [(&xa, &out_a), (&xb, &out_b)] {
            for (i, row) in x.chunks_exact(3).enumerate() {
                let want = null_line(i, row);
                let got = &out[i * 9..(i + 1) * 9];
                assert_eq!(got[0].to_bits(), want.fval.to_bits(), "particle {i}");
                assert_eq!(
                    &got[4..9],
                    &[want.obj_norm[0], want.obj_norm[1], want.obj_phys[0], want.obj_phys[1], want.g[0]]
                );
            }
        }
        assert_eq!(out_b[18], -7.0, "nothing written beyond the records");
        // A collected ticket is gone.
        let s = prfit_poll(c, ta, 0.0, out_a.as_mut_ptr(), out_a.len(), &mut ready);
        assert_eq!(s, code(PrfitStatus::InvalidArgument));
        assert!(last_error().contains("not in flight"), "{}", last_error());
        prfit_client_free(c);
    }
}

fn last_error() -> String {
    let mut buf = [0 as c_char; 512];
    // SAFETY: `buf` is writable for its length.
    unsafe { prfit_last_error(buf.as_mut_ptr(), buf.len()) };
    // SAFETY: NUL-terminated by `prfit_last_error`.
    unsafe { CStr::from_ptr(buf.as_ptr()) }.to_string_lossy().into_owned()
}

#[test]
fn ffi_calls_against_a_server() {
    let server = Server::start("ffi");
    let service = CString::new(server.service.clone()).unwrap();
    let code = |s: PrfitStatus| s.code();
    // SAFETY: every pointer below is NULL or points to a live local of sufficient size, and the
    // handle is used by this thread only and freed once.
    unsafe {
        let c = prfit_client_new(service.as_ptr(), 30.0);
        assert!(!c.is_null(), "connect: {}", last_error());

        let (mut id, mut dim, mut width, mut n_obj, mut n_con) = (0u64, 0u32, 0u32, 0u32, 0u32);
        let s = prfit_load_model(
            c,
            c"null:4".as_ptr(),
            ptr::null(),
            &mut id,
            &mut dim,
            &mut width,
            &mut n_obj,
            &mut n_con,
        );
        assert_eq!(s, 0, "{}", last_error());
        assert_eq!((dim, width, n_obj, n_con), (4, 9, 2, 1));
        // Optional outputs may be NULL; the id is stable.
        let mut id2 = 0u64;
        let s = prfit_load_model(
            c,
            c"null:4".as_ptr(),
            c"hrc".as_ptr(),
            &mut id2,
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
        );
        assert_eq!((s, id2), (0, id));

        // Two particles, the second non-finite; the buffer has room to spare behind the records.
        let x = [0.5, -0.5, 0.25, 0.0, 0.1, f64::NAN, 0.2, 0.3];
        let mut out = [-7.0; 20];
        let s = prfit_evaluate(c, id, x.as_ptr(), 2, 4, out.as_mut_ptr(), out.len());
        assert_eq!(s, 0, "{}", last_error());
        let want = null_line(0, &x[..4]);
        assert_eq!(out[0].to_bits(), want.fval.to_bits());
        assert_eq!(
            &out[4..9],
            &[want.obj_norm[0], want.obj_norm[1], want.obj_phys[0], want.obj_phys[1], want.g[0]]
        );
        assert_eq!(out[9], 1e14, "invalid_input penalty");
        assert_eq!(out[10], 45.0, "stage invalid_input");
        assert!(out[18..].iter().all(|&v| v == -7.0), "nothing written beyond n * record_width");

        // Buffer too small: refused before sending, out untouched.
        let mut small = [-7.0; 17];
        let s = prfit_evaluate(c, id, x.as_ptr(), 2, 4, small.as_mut_ptr(), small.len());
        assert_eq!(s, code(PrfitStatus::BufferTooSmall));
        assert!(last_error().contains("need 18"), "{}", last_error());
        assert!(small.iter().all(|&v| v == -7.0));

        // Wrong dimension: the server's status is mirrored.
        let s = prfit_evaluate(c, id, x.as_ptr(), 2, 3, out.as_mut_ptr(), out.len());
        assert_eq!(s, code(PrfitStatus::DimensionMismatch), "{}", last_error());
        assert_eq!(prfit_last_status(), s);

        // A model id nobody loaded.
        let s = prfit_evaluate(c, id ^ 0x5a5a, x.as_ptr(), 2, 4, out.as_mut_ptr(), out.len());
        assert_eq!(s, code(PrfitStatus::UnknownModel), "{}", last_error());

        // Overlapping input and output, empty batches, NULL buffers.
        let mut both = [0.0; 40];
        let s = prfit_evaluate(c, id, both.as_ptr(), 2, 4, both.as_mut_ptr().add(4), 20);
        assert_eq!((s, last_error().as_str()), (code(PrfitStatus::InvalidArgument), "x and out overlap"));
        let s = prfit_evaluate(c, id, x.as_ptr(), 0, 4, out.as_mut_ptr(), out.len());
        assert_eq!(s, code(PrfitStatus::InvalidArgument));
        let s = prfit_evaluate(c, id, ptr::null(), 2, 4, out.as_mut_ptr(), out.len());
        assert_eq!((s, last_error().as_str()), (code(PrfitStatus::InvalidArgument), "x is NULL"));

        // Failed loads write nothing and report the server's status.
        let mut untouched = 99u64;
        let s = prfit_load_model(
            c,
            c"null:0".as_ptr(),
            ptr::null(),
            &mut untouched,
            &mut dim,
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
        );
        assert_eq!(s, code(PrfitStatus::ModelError), "{}", last_error());
        assert_eq!((untouched, dim), (99, 4));
        let s = prfit_load_model(
            c,
            ptr::null(),
            ptr::null(),
            &mut untouched,
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
        );
        assert_eq!((s, last_error().as_str()), (code(PrfitStatus::InvalidArgument), "structure is NULL"));
        let s = prfit_load_model(
            c,
            c"null:4".as_ptr(),
            ptr::null(),
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
        );
        assert_eq!((s, last_error().as_str()), (code(PrfitStatus::InvalidArgument), "model_id is NULL"));

        // The handle still works after all the failures.
        let s = prfit_evaluate(c, id, x.as_ptr(), 1, 4, out.as_mut_ptr(), 9);
        assert_eq!(s, 0, "{}", last_error());
        prfit_client_free(c);
    }
}

#[test]
fn header_compiles_as_c99_and_cxx() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let include = manifest_dir().join("include");
    let src = dir.join(format!("prfit-c-header-{}.c", std::process::id()));
    std::fs::write(
        &src,
        "#include \"prfit.h\"\n\
         int probe(prfit_client *c, uint64_t id, const double *x, double *out) {\n\
             prfit_status s = (prfit_status)prfit_evaluate(c, id, x, 1, 1, out, 9);\n\
             return s == PRFIT_STATUS_OK ? PRFIT_RECORD_FVAL : (int)PRFIT_STATUS_TIMEOUT;\n\
         }\n",
    )
    .unwrap();
    let mut c = Command::new(c_compiler());
    c.args(["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-fsyntax-only", "-I"])
        .arg(&include)
        .arg(&src);
    compile(c, "prfit.h as C99");
    let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".to_owned());
    let mut cpp = Command::new(cxx);
    cpp.args(["-std=c++11", "-x", "c++", "-Wall", "-Wextra", "-pedantic", "-Werror", "-fsyntax-only", "-I"])
        .arg(&include)
        .arg(&src);
    compile(cpp, "prfit.h as C++11");
}
