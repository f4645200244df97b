use std::fs;
use std::path::Path;

use prfit_core::evaluation::Stage;

use super::*;
use crate::data::tests::sample_result;
use crate::data::{ParameterMeta, Particle, StructureRun, select_designs};
use crate::run::SynthTask;

fn figures() -> Vec<Figure> {
    vec![
        Figure {
            stem: "pareto_f1_f3".into(),
            title: "Pareto front f1 <vs> f3".into(),
            caption: "a & b".into(),
        },
        Figure { stem: "radar_compromise".into(), title: "Radar".into(), caption: "\"quoted\"".into() },
    ]
}

/// The sample with a third parameter for the second structure, NaN, -0, ±inf and inexact
/// decimals in places the files must reproduce exactly.
fn varied_result() -> SynthResult {
    let mut r = sample_result();
    let s1 = &mut r.structures[1];
    s1.parameters.push(ParameterMeta { name: "c".into(), lower: 0.0, upper: 1.0, unit: "m".into() });
    for p in &mut s1.particles {
        p.params.push(0.1 + 0.2);
    }
    let s0 = &mut r.structures[0].particles;
    s0[0].phys[0] = f64::NAN; // valid Pareto member without a physical f1
    s0[0].params[0] = -0.0;
    s0[2].phys[1] = f64::INFINITY;
    s0[2].phys[2] = 1.0 / 3.0;
    s0[1].fval = f64::NAN;
    s0[3].params[1] = f64::MIN_POSITIVE;
    r
}

fn bits(v: Option<f64>) -> Option<u64> {
    v.map(f64::to_bits)
}

fn nan_null(v: f64) -> Option<u64> {
    bits((!v.is_nan()).then_some(v))
}

/// Asserts that `row` holds exactly particle `i` of `run` with `n` parameter columns.
fn assert_pareto_row(row: &ParetoRow, run: &StructureRun, i: usize, n: usize, names: &[&str]) {
    let p = &run.particles[i];
    assert_eq!(row.structure, run.name);
    assert_eq!(row.params.len(), n);
    for (j, &v) in row.params.iter().enumerate() {
        assert_eq!(bits(v), p.params.get(j).and_then(|&x| nan_null(x)), "{} p{}", run.name, j + 1);
    }
    let got: Vec<&str> = row.objectives.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(got, names);
    for (k, o) in row.objectives.iter().enumerate() {
        assert_eq!(bits(o.phys), nan_null(p.phys[k]), "{} {}_phys", run.name, o.name);
        assert_eq!(bits(o.norm), nan_null(p.norm[k]), "{} {}_norm", run.name, o.name);
    }
    assert_eq!(row.soft_ok, p.soft_ok(&run.constraints));
    let x = &row.extra;
    assert_eq!(x.assembly_mode, p.assembly_mode.map(i32::from));
    assert_eq!(x.elbow_signs, p.elbow_signs.as_ref().map(crate::data::elbow_signs_text));
    assert_eq!(bits(x.link_outer_diameter_m), nan_null(p.link_section[0]));
    assert_eq!(bits(x.link_wall_thickness_m), nan_null(p.link_section[1]));
}

fn write(r: &SynthResult, dir: &Path) {
    write_artifacts(r, &select_designs(r), &figures(), &SynthTask::hrc(), dir).unwrap();
}

#[test]
fn files_exist_and_parse() {
    let r = varied_result();
    let dir = tempfile::tempdir().unwrap();
    write(&r, dir.path());
    for f in ["summary.json", "pareto.csv", "pareto.parquet", "particles.parquet", "report.html"] {
        assert!(dir.path().join(f).is_file(), "{f}");
    }
    for run in &r.structures {
        let sub = dir.path().join("structures").join(&run.name);
        assert!(read_pareto_csv(sub.join("pareto.csv")).is_ok());
        assert!(read_pareto_parquet(sub.join("pareto.parquet")).is_ok());
    }
    assert!(dir.path().join("structures/6-RUS:G6P4/pareto.csv").is_file());
    let text = fs::read_to_string(dir.path().join("summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    // An infinite best value is spelled out, not confused with "none".
    assert_eq!(v["structures"][0]["best"]["f3"]["phys"], "inf");
    assert_eq!(v["structures"][0]["best"]["f1"]["phys"], 4.0);
}

#[test]
fn csv_header_is_the_interface() {
    let r = varied_result();
    let dir = tempfile::tempdir().unwrap();
    write(&r, dir.path());
    let first_line = |p: &Path| fs::read_to_string(p).unwrap().lines().next().unwrap().to_owned();
    let extra = "assembly_mode,elbow_signs,rated_power_w,link_outer_diameter_m,link_wall_thickness_m";
    assert_eq!(
        first_line(&dir.path().join("pareto.csv")),
        format!("structure,p1,p2,p3,f1_phys,f1_norm,f3_phys,f3_norm,f4_phys,f4_norm,soft_ok,{extra}")
    );
    assert_eq!(
        first_line(&dir.path().join("structures/6-RUS:G6P4/pareto.csv")),
        format!("structure,p1,p2,f1_phys,f1_norm,f3_phys,f3_norm,f4_phys,f4_norm,soft_ok,{extra}")
    );
    // The sample's structures are not the layouts of their names: named normalized columns only.
    assert_eq!(first_line(&dir.path().join("structures/6-RRRS:G6P4/parameters.csv")), "a,b,c");
    let t = read_pareto_csv(dir.path().join("pareto.csv")).unwrap();
    assert_eq!(t.parameters, 3);
    assert_eq!(t.objectives, ["f1", "f3", "f4"]);
}

#[test]
fn pareto_rows_are_the_pareto_members_bit_for_bit() {
    let r = varied_result();
    let dir = tempfile::tempdir().unwrap();
    write(&r, dir.path());
    let names = ["f1", "f3", "f4"];
    for table in [
        read_pareto_csv(dir.path().join("pareto.csv")).unwrap(),
        read_pareto_parquet(dir.path().join("pareto.parquet")).unwrap(),
    ] {
        assert_eq!(table.rows.len(), r.combined_pareto.len());
        for (row, &(s, i)) in table.rows.iter().zip(&r.combined_pareto) {
            assert_pareto_row(row, &r.structures[s], i, 3, &names);
        }
        // The 2-parameter structure leaves p3 empty.
        let short = table.rows.iter().find(|row| row.structure == "6-RUS:G6P4").unwrap();
        assert_eq!(short.params[2], None);
    }
    for run in &r.structures {
        let sub = dir.path().join("structures").join(&run.name);
        for table in [
            read_pareto_csv(sub.join("pareto.csv")).unwrap(),
            read_pareto_parquet(sub.join("pareto.parquet")).unwrap(),
        ] {
            assert_eq!(table.parameters, run.parameters.len());
            assert_eq!(table.rows.len(), run.pareto.len());
            for (row, &i) in table.rows.iter().zip(&run.pareto) {
                assert_pareto_row(row, run, i, run.parameters.len(), &names);
            }
        }
    }
    // The soft_ok column distinguishes the soft violator (0, 2) from (0, 0).
    let own = read_pareto_csv(dir.path().join("structures/6-RUS:G6P4/pareto.csv")).unwrap();
    assert_eq!(own.rows.iter().map(|row| row.soft_ok).collect::<Vec<_>>(), [true, false]);
    // NaN is an empty field, -0 and inf survive.
    let text = fs::read_to_string(dir.path().join("structures/6-RUS:G6P4/pareto.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines[1].starts_with("6-RUS:G6P4,-0,0.5,,100,"), "{}", lines[1]);
    assert!(lines[2].contains(",inf,"), "{}", lines[2]);
    // Mode, elbow signs, no f5/f6 for a rated power, the link section.
    assert!(lines[1].ends_with(",true,3,+-+-0-,,0.03,0.002"), "{}", lines[1]);
}

#[test]
fn particles_parquet_holds_every_particle() {
    let r = varied_result();
    let dir = tempfile::tempdir().unwrap();
    write(&r, dir.path());
    let rows = read_particles_parquet(dir.path().join("particles.parquet")).unwrap();
    let all: Vec<(&StructureRun, &Particle)> =
        r.structures.iter().flat_map(|run| run.particles.iter().map(move |p| (run, p))).collect();
    assert_eq!(rows.len(), all.len());
    for (row, (run, p)) in rows.iter().zip(all) {
        assert_eq!(row.structure, run.name);
        assert_eq!(row.iteration, p.iteration as i32);
        assert_eq!(row.params.len(), 3);
        for (j, &v) in row.params.iter().enumerate() {
            assert_eq!(bits(v), p.params.get(j).and_then(|&x| nan_null(x)));
        }
        assert_eq!(row.fval.to_bits(), p.fval.to_bits());
        assert_eq!(row.stage, p.stage.name());
        assert_eq!(row.stage_code, i32::from(p.stage.code()));
        assert_eq!(row.assembly_mode, p.assembly_mode.map(i32::from));
        assert_eq!(row.elbow_signs, p.elbow_signs.as_ref().map(crate::data::elbow_signs_text));
        for (k, o) in row.objectives.iter().enumerate() {
            assert_eq!(o.name, run.objectives[k].name);
            assert_eq!(bits(o.phys), nan_null(p.phys[k]));
            assert_eq!(bits(o.norm), nan_null(p.norm[k]));
        }
        assert_eq!(row.valid, p.is_valid());
        assert_eq!(row.soft_ok, p.soft_ok(&run.constraints));
    }
    assert_eq!(rows[1].stage, "ref_ik_failed");
    assert!(rows[1].fval.is_nan() && rows[1].assembly_mode.is_none() && rows[1].elbow_signs.is_none());
    assert_eq!(rows[0].elbow_signs.as_deref(), Some("+-+-0-"));
}

#[test]
fn parquet_row_groups_split_and_rejoin() {
    let r = varied_result();
    let members: Vec<(usize, usize)> =
        (0..40).map(|k| (k % 2, k % r.structures[k % 2].particles.len())).collect();
    let t = table::pareto_table(&r, None, &members);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.parquet");
    parquet_io::write_pareto_parquet_grouped(&t, &path, 7).unwrap();
    use parquet::file::reader::FileReader;
    let reader =
        parquet::file::serialized_reader::SerializedFileReader::new(fs::File::open(&path).unwrap()).unwrap();
    assert_eq!(reader.metadata().num_row_groups(), 6);
    let back = read_pareto_parquet(&path).unwrap();
    assert_eq!(back.rows.len(), 40);
    for (a, b) in back.rows.iter().zip(&t.rows) {
        assert_eq!(a.structure, b.structure);
        assert_eq!(
            a.params.iter().map(|&v| bits(v)).collect::<Vec<_>>(),
            b.params.iter().map(|&v| bits(v)).collect::<Vec<_>>()
        );
        for (x, y) in a.objectives.iter().zip(&b.objectives) {
            assert_eq!((bits(x.phys), bits(x.norm)), (bits(y.phys), bits(y.norm)));
        }
    }
}

#[test]
fn summary_json_fields() {
    let r = sample_result();
    let dir = tempfile::tempdir().unwrap();
    write(&r, dir.path());
    let text = fs::read_to_string(dir.path().join("summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["settings"]["seed"], 1);
    assert_eq!(v["settings"]["structures"][1], "6-RRRS:G6P4");
    assert_eq!(v["wall_s"], 1.0);
    assert_eq!(v["time_limited"], false);
    assert_eq!(v["evaluations"], 6);
    assert_eq!(v["combined_pareto_size"], 3);
    let s0 = &v["structures"][0];
    assert_eq!(s0["name"], "6-RUS:G6P4");
    assert_eq!(s0["catalog_name"], "CAT_6-RUS");
    assert_eq!(s0["chain"], "6-RUS");
    assert_eq!(
        (s0["evaluations"].as_u64(), s0["valid"].as_u64(), s0["pareto_size"].as_u64()),
        (Some(4), Some(3), Some(2))
    );
    assert_eq!(s0["iterations"], 1);
    assert_eq!(s0["wall_s"], 0.5);
    assert_eq!(s0["stages"], serde_json::json!({ "valid": 3, "ref_ik_failed": 1 }));
    // f1 maximized: phys over valid 1, 3, 4 → 4; f4 minimized: 3, 2.5, 4 → 2.5.
    assert_eq!(
        s0["best"]["f1"],
        serde_json::json!({ "unit": "Nm", "maximize": true, "phys": 4.0, "norm": 100.0 })
    );
    assert_eq!(s0["best"]["f4"]["phys"], 2.5);
    assert_eq!(s0["best"]["f4"]["norm"], 250.0);
    let designs = v["selected_designs"].as_array().unwrap();
    let labels: Vec<&str> = designs.iter().map(|d| d["label"].as_str().unwrap()).collect();
    let expected: Vec<String> = select_designs(&r).into_iter().map(|d| d.label).collect();
    assert_eq!(labels, expected);
    assert_eq!(labels[5], "best_f1_6-RRRS");
    assert_eq!(v["compromise_objectives"], serde_json::json!(["f3", "f4"]));
    let d = &designs[5];
    assert_eq!((d["kind"].as_str(), d["chain"].as_str()), (Some("best_f1"), Some("6-RRRS")));
    assert_eq!(d["structure"], "6-RRRS:G6P4");
    assert_eq!(d["objectives"]["f1"], serde_json::json!({ "phys": 0.5, "norm": 50.0 }));
    assert_eq!(d["parameters"], serde_json::json!({ "a": 0.0, "b": 0.5 }));
    // No f5 and f6 in the sample: no rated power.
    assert!(d["rated_power_w"].is_null());
    // Fixed key order: settings first, objectives in record order.
    let pos = |k: &str| text.find(k).unwrap();
    let top = ["settings", "wall_s", "time_limited", "evaluations", "structures", "combined_pareto_size"];
    let at: Vec<usize> = top.iter().map(|k| pos(&format!("\n  \"{k}\": "))).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{at:?}");
    assert!(pos("\"f1\": {") < pos("\"f3\": {") && pos("\"f3\": {") < pos("\"f4\": {"));
}

/// The sample with particle 2 of 6-RUS:G6P4 at a normalized f3 of 40: in reach of the
/// convergence reference point (f3 < 100), so that its front has a hypervolume.
fn converging_result() -> SynthResult {
    let mut r = sample_result();
    r.structures[0].particles[2].norm[1] = 40.0;
    r.update_pareto();
    r
}

fn summary_json(r: &SynthResult) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    write(r, dir.path());
    serde_json::from_str(&fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap()
}

#[test]
fn summary_convergence_per_structure() {
    let v = summary_json(&converging_result());
    let c = &v["structures"][0]["convergence"];
    assert_eq!(c["valid_so_far"], serde_json::json!([1, 3]));
    // Iteration 1 brings (f3, f4) = (40, 250): (100 − 40)(1000 − 250) / (100 · 1000).
    assert_eq!(c["hypervolume_f3_f4"], serde_json::json!([0.0, 0.45]));
    // A front that appeared in the window (1 iteration) is moving, without a growth figure.
    assert_eq!((c["window_iterations"].as_u64(), c["front_moving"].as_bool()), (Some(1), Some(true)));
    assert!(c["hypervolume_growth"].is_null());
    // 6-RRRS:G6P4's f3 values (500, 210) are all beyond the reference point: no front to judge.
    let c1 = &v["structures"][1]["convergence"];
    assert_eq!(c1["hypervolume_f3_f4"], serde_json::json!([0.0, 0.0]));
    assert!(c1["front_moving"].is_null() && c1["window_iterations"].is_null());
    assert_eq!(
        v["convergence"],
        serde_json::json!({
            "objectives": ["f3", "f4"],
            "reference_point": [100.0, 1000.0],
            "window_fraction": 0.1,
            "moving_threshold": 0.01
        })
    );
}

#[test]
fn summary_convergence_depends_on_the_particles_only() {
    let r = converging_result();
    let sections = |v: &serde_json::Value| -> Vec<String> {
        let mut out: Vec<String> = (0..2).map(|s| v["structures"][s]["convergence"].to_string()).collect();
        out.push(v["convergence"].to_string());
        out
    };
    let a = sections(&summary_json(&r));
    // Same particles, other wall times and a shuffled order of evaluation within an iteration.
    let mut same = r.clone();
    same.wall_s = 99.0;
    for run in &mut same.structures {
        run.wall_s = 7.0;
    }
    same.structures[0].particles.swap(2, 3);
    same.update_pareto();
    assert_eq!(sections(&summary_json(&same)), a);
    // Other particles, other data.
    let mut other = r.clone();
    other.structures[0].particles[2].norm[2] = 100.0;
    other.update_pareto();
    assert_ne!(sections(&summary_json(&other)), a);
}

#[test]
fn report_says_which_fronts_still_move_in_display_units() {
    let mut r = converging_result();
    for run in &mut r.structures {
        run.constraints.push(crate::data::ConstraintMeta {
            name: "clamping_distance".into(),
            hard: false,
            limit: Some(0.03),
            unit: "m".into(),
        });
        for p in &mut run.particles {
            p.constraints.push(-1.0);
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let figures = vec![
        Figure { stem: "convergence".into(), title: "Convergence".into(), caption: "c".into() },
        Figure { stem: "stage_mix".into(), title: "Stage mix".into(), caption: "s".into() },
    ];
    write_artifacts(&r, &select_designs(&r), &figures, &SynthTask::hrc(), dir.path()).unwrap();
    let html = fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(html.contains("<strong>Still moving:</strong> 6-RUS:G6P4 — more iterations"), "moving statement");
    assert!(html.contains("still moving (new front in the last 1 iterations)"));
    assert!(html.contains("no f3–f4 front to judge"));
    assert!(
        html.contains("href=\"figures/stage_mix.svg\"") && html.contains("href=\"figures/convergence.svg\"")
    );
    // The stage counts moved to the figure; units are those of the figures.
    assert!(!html.contains("ref_ik_failed 1") && !html.contains(">Stages<"));
    assert!(html.contains("f3 [mm]") && html.contains("f1 [Nm]") && !html.contains("f3 [m]"));
    assert!(html.contains("f3 ≥ 30.0 mm (clamping_distance)"), "soft limit in display units");
    assert!(html.contains("f1_soft (limit 5.000 Nm)"));
    assert!(html.contains("compromise_6-RUS") && html.contains("Rated power [W]"));
}

#[test]
fn summary_best_is_null_without_valid_particles() {
    let mut r = sample_result();
    for p in &mut r.structures[1].particles {
        p.stage = Stage::from_code(32).unwrap();
    }
    r.update_pareto();
    let dir = tempfile::tempdir().unwrap();
    write(&r, dir.path());
    let v: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(v["structures"][1]["valid"], 0);
    assert!(v["structures"][1]["best"]["f1"]["phys"].is_null());
    assert!(v["structures"][1]["best"]["f1"]["norm"].is_null());
    let html = fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(
        html.contains("<tr class=\"novalid\"><td>–</td><td class=\"l\">6-RRRS:G6P4 <small>(no valid design)")
    );
    // The structure without valid designs comes last in each ranking table.
    let table = &html[html.find("<h3>f1").unwrap()..];
    assert!(table.find("6-RUS:G6P4").unwrap() < table.find("6-RRRS:G6P4").unwrap());
}

#[test]
fn report_references_figures_and_structures_escaped() {
    let mut r = sample_result();
    r.structures[0].catalog_name = "CAT<script>".into();
    let dir = tempfile::tempdir().unwrap();
    write(&r, dir.path());
    let html = fs::read_to_string(dir.path().join("report.html")).unwrap();
    for f in figures() {
        assert!(html.contains(&format!("src=\"figures/{}.svg\"", f.stem)), "{}", f.stem);
    }
    for run in &r.structures {
        assert!(html.contains(&run.name));
    }
    assert!(html.contains("Pareto front f1 &lt;vs&gt; f3"));
    assert!(html.contains("a &amp; b") && html.contains("&quot;quoted&quot;"));
    assert!(html.contains("CAT&lt;script&gt;") && !html.contains("<script>"));
    assert!(html.contains("Compromise") && html.contains("Best f4"));
    for f in ["f1", "f2", "f3", "f4", "f5", "f6"] {
        assert!(html.contains(&format!("<dt>{f} — ")), "{f}");
    }
    assert!(html.contains("soft_ok = false"));
    // Ranking by f1: 6-RRRS has the best normalized f1 (50 < 100).
    let table = &html[html.find("<h3>f1").unwrap()..];
    assert!(table.find("6-RRRS:G6P4").unwrap() < table.find("6-RUS:G6P4").unwrap());
    assert!(!html.contains("http://") && !html.contains("https://"));
}

#[test]
fn writing_twice_is_byte_identical() {
    let r = varied_result();
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    write(&r, a.path());
    write(&r, b.path());
    write(&r, b.path()); // overwriting gives the same bytes too
    let files = [
        "summary.json",
        "pareto.csv",
        "pareto.parquet",
        "particles.parquet",
        "report.html",
        "structures/6-RUS:G6P4/pareto.csv",
        "structures/6-RUS:G6P4/pareto.parquet",
        "structures/6-RRRS:G6P4/pareto.csv",
        "structures/6-RRRS:G6P4/pareto.parquet",
        "structures/6-RUS:G6P4/parameters.csv",
        "structures/6-RRRS:G6P4/parameters.csv",
    ];
    for f in files {
        assert_eq!(fs::read(a.path().join(f)).unwrap(), fs::read(b.path().join(f)).unwrap(), "{f}");
    }
}

#[test]
fn inconsistent_results_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let mut r = sample_result();
    r.structures[0].name = "../escape".into();
    assert!(matches!(
        write_artifacts(&r, &[], &[], &SynthTask::hrc(), dir.path()),
        Err(ArtifactError::Inconsistent(_))
    ));
    let r = sample_result();
    let mut designs = select_designs(&r);
    designs[0].member = (0, 99);
    assert!(matches!(
        write_artifacts(&r, &designs, &[], &SynthTask::hrc(), dir.path()),
        Err(ArtifactError::Inconsistent(_))
    ));
    let mut r = sample_result();
    r.combined_pareto.push((5, 0));
    assert!(matches!(
        write_artifacts(&r, &[], &[], &SynthTask::hrc(), dir.path()),
        Err(ArtifactError::Inconsistent(_))
    ));
    // Design labels are file names, each once.
    let r = sample_result();
    for labels in [["a/b", "c"], ["..", "c"], ["same", "same"]] {
        let mut designs = select_designs(&r);
        for (d, label) in designs.iter_mut().zip(labels) {
            d.label = label.to_owned();
        }
        let e = write_artifacts(&r, &designs, &[], &SynthTask::hrc(), dir.path()).unwrap_err();
        assert!(matches!(e, ArtifactError::Inconsistent(_)), "{e}");
        assert!(e.to_string().contains("design label"), "{e}");
    }
}

#[test]
fn readers_report_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.csv");
    fs::write(&p, "structure,p1,f1_phys,soft_ok\nx,1,2,true\n").unwrap();
    assert!(matches!(read_pareto_csv(&p), Err(ArtifactError::Format { .. })));
    let extra = "assembly_mode,elbow_signs,rated_power_w,link_outer_diameter_m,link_wall_thickness_m";
    fs::write(&p, "structure,p1,f1_phys,f1_norm,soft_ok\nx,1,2,2,true\n").unwrap();
    assert!(matches!(read_pareto_csv(&p), Err(ArtifactError::Format { .. })), "no extra columns");
    for row in ["x,1,oops,2,true,,,,,", "x,1,1,2,true,1.5,,,,", "x,1,1,2,true,,+-+,,,"] {
        fs::write(&p, format!("structure,p1,f1_phys,f1_norm,soft_ok,{extra}\n{row}\n")).unwrap();
        assert!(matches!(read_pareto_csv(&p), Err(ArtifactError::Format { .. })), "{row}");
    }
    fs::write(&p, format!("structure,p1,f1_phys,f1_norm,soft_ok,{extra}\nx,1,1,2,true,7,+-0+-+,2.5,,\n"))
        .unwrap();
    let ok = read_pareto_csv(&p).unwrap();
    assert_eq!(ok.rows[0].extra.elbow_signs.as_deref(), Some("+-0+-+"));
    assert_eq!((ok.rows[0].extra.assembly_mode, ok.rows[0].extra.rated_power_w), (Some(7), Some(2.5)));
    fs::write(&p, "scale,scale_m\n1,x\n").unwrap();
    assert!(matches!(read_parameters_csv(&p), Err(ArtifactError::Format { .. })));
    assert!(matches!(read_pareto_csv(dir.path().join("missing.csv")), Err(ArtifactError::Io { .. })));
    assert!(matches!(read_particles_parquet(&p), Err(ArtifactError::Parquet { .. })));
}

/// A result of real evaluations: the committed valid HRC particles of two structures
/// (docs/model.md §4.4), decoded as the run decodes its records.
fn real_result() -> SynthResult {
    use prfit_core::evaluation::{Model, Workspace, evaluate_record};
    use prfit_core::task::Task;
    use prfit_testkit::valid::VALID;

    let names = ["6-RUS:G6P4", "6-RRRS:G6P4"];
    let objectives = SynthTask::hrc().objectives();
    let structures = names
        .iter()
        .map(|&name| {
            let model = Model::compile(name, Task::hrc(), "hrc").unwrap();
            let mut run = crate::run::structure_run(&model, name, &objectives).unwrap();
            let set = VALID.iter().find(|v| v.structure == name).unwrap();
            let w = model.record().width();
            let mut records = vec![0.0; set.particles.len() * w];
            let mut ws = Workspace::new(&model);
            for (p, out) in set.particles.iter().zip(records.chunks_exact_mut(w)) {
                evaluate_record(&model, p, &mut ws, out);
            }
            let x: Vec<f64> = set.particles.iter().flat_map(|p| p.iter().copied()).collect();
            run.particles = crate::run::particles(&model, &x, &records, 0).unwrap();
            run
        })
        .collect();
    let mut result = SynthResult {
        settings: crate::data::SynthSettings {
            structures: names.map(str::to_owned).to_vec(),
            particles: 2,
            iterations: 0,
            time_limit_s: None,
            seed: 1,
            objectives,
            task: "hrc".into(),
            task_id: SynthTask::hrc().id(),
            evaluator: "in-process".into(),
            init: crate::mopso::Init::Uniform,
            dominance: crate::mopso::Dominance::Penalty,
            guidance: crate::mopso::Guidance::Reference,
            shard: None,
        },
        structures,
        combined_pareto: Vec::new(),
        wall_s: 1.0,
        time_limited: false,
    };
    result.update_pareto();
    assert!(result.structures.iter().all(|r| !r.pareto.is_empty()), "valid particles form Pareto sets");
    result
}

#[test]
fn real_designs_carry_their_physical_description() {
    use prfit_core::evaluation::{Model, Workspace, evaluate_detail};
    use prfit_core::task::Task;

    let r = real_result();
    let designs = select_designs(&r);
    assert!(!designs.is_empty());
    let (dir, again) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    write_artifacts(&r, &designs, &[], &SynthTask::hrc(), dir.path()).unwrap();
    write_artifacts(&r, &designs, &[], &SynthTask::hrc(), again.path()).unwrap();

    // pareto.csv: mode and elbow signs of the particle, rated power f5·f6, no design search.
    let combined = read_pareto_csv(dir.path().join("pareto.csv")).unwrap();
    let parquet = read_pareto_parquet(dir.path().join("pareto.parquet")).unwrap();
    assert_eq!(combined.rows, parquet.rows);
    for (row, &(s, i)) in combined.rows.iter().zip(&r.combined_pareto) {
        let (run, p) = (&r.structures[s], &r.structures[s].particles[i]);
        let phys = |name: &str| p.phys[run.objectives.iter().position(|o| o.name == name).unwrap()];
        let x = &row.extra;
        assert_eq!(x.assembly_mode, p.assembly_mode.map(i32::from));
        let signs = x.elbow_signs.as_deref().expect("a valid design has elbow signs");
        assert_eq!(signs, crate::data::elbow_signs_text(&p.elbow_signs.unwrap()));
        assert!(signs.len() == 6 && signs.bytes().all(|b| b"+-0".contains(&b)), "{signs}");
        assert_eq!(x.rated_power_w, Some(phys("f5") * phys("f6")));
        assert!(x.rated_power_w.unwrap() > 0.0);
        assert_eq!((x.link_outer_diameter_m, x.link_wall_thickness_m), (None, None), "default section");
    }

    for run in &r.structures {
        let model = Model::compile(&run.name, Task::hrc(), "hrc").unwrap();
        let layout = model.layout();
        // parameters.csv: the layout names, then the physical values in m and deg.
        let t = read_parameters_csv(dir.path().join("structures").join(&run.name).join("parameters.csv"))
            .unwrap();
        let n = layout.len();
        let names: Vec<&str> = layout.parameters().iter().map(|p| p.name).collect();
        assert_eq!(t.columns[..n], names[..]);
        assert_eq!(t.columns.len(), 2 * n);
        assert_eq!(t.columns[n], "scale_m");
        assert!(
            t.columns.contains(&"leg_alpha2_deg".to_owned())
                && t.columns.contains(&"base_radius_m".to_owned())
        );
        assert_eq!(t.rows.len(), run.pareto.len());
        for (row, &i) in t.rows.iter().zip(&run.pareto) {
            let p = &run.particles[i].params;
            let physical = layout.physical(p).unwrap();
            for (k, unit) in layout.physical_units().into_iter().enumerate() {
                assert_eq!(bits(row[k]), bits(Some(p[k])), "{} normalized", names[k]);
                let want =
                    if t.columns[n + k].ends_with("_deg") { physical[k].to_degrees() } else { physical[k] };
                assert_eq!(bits(row[n + k]), bits(Some(want)), "{} ({unit:?})", t.columns[n + k]);
            }
        }
    }

    // designs/<label>.toml: the robot of the layout, its mode at the trajectory start.
    for d in &designs {
        let name = format!("designs/{}.toml", d.label);
        let text = fs::read_to_string(dir.path().join(&name)).unwrap();
        assert_eq!(fs::read(again.path().join(&name)).unwrap(), text.as_bytes(), "{name} reproducible");
        let run = &r.structures[d.member.0];
        let p = &run.particles[d.member.1];
        let spec = prfit_core::input::parse_robot_file(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let model = Model::compile(&run.name, Task::hrc(), "hrc").unwrap();
        let want = model.layout().to_robot(&p.params).unwrap();
        let got = &spec.description;
        assert_eq!(
            (got.structure, got.mounting, got.base_position),
            (want.structure, want.mounting, want.base_position)
        );
        assert_eq!(
            (got.leg.a, got.leg.d, got.base.radius, got.platform.pair_distance),
            (want.leg.a, want.leg.d, want.base.radius, want.platform.pair_distance)
        );
        assert!((got.base_rotation.z - want.base_rotation.z).abs() < 1e-14);
        assert_eq!(spec.inertia.payload, model.task().inertial_model().payload, "the task's payload");
        let signs = crate::data::elbow_signs_text(&p.elbow_signs.unwrap());
        assert!(
            text.contains(&format!("assembly mode {}, elbow signs {signs}", p.assembly_mode.unwrap())),
            "{text}"
        );
        // The header's command reproduces the evaluation's joint positions at the trajectory start.
        let pose_arg = text.lines().find_map(|l| l.split("--pose=").nth(1)).expect("prfit robot command");
        let deg: Vec<f64> = pose_arg.split(',').map(|v| v.parse().unwrap()).collect();
        let pose = [deg[0], deg[1], deg[2], deg[3].to_radians(), deg[4].to_radians(), deg[5].to_radians()];
        let query = prfit_core::analysis::PoseQuery { pose, ..Default::default() };
        let a = prfit_core::analysis::analyze_pose(&spec, &query).unwrap();
        let (_, detail) = evaluate_detail(&model, &p.params, &mut Workspace::new(&model));
        let robot = prfit_core::robot::Robot::new(&want);
        let mut frames = prfit_core::kinematics::LegFrames::default();
        for (leg, q) in detail.samples[0].q.iter().enumerate() {
            prfit_core::kinematics::leg_fk(&robot.legs[leg], q, &mut frames);
            for (j, o) in frames.pos.iter().enumerate() {
                let o = robot.base_frames[leg].transform_point(o);
                let got = nalgebra::Vector3::from(a.joint_positions[leg][j]);
                assert!((got - o).norm() < 1e-9, "{name} leg {} O{j}: {got} vs {o}", leg + 1);
            }
        }
    }

    // The report's dimension table names every design's file and its quantities.
    let html = fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(html.contains("<h2>Dimensions of the selected designs</h2>"));
    assert!(
        html.contains("base_radius [mm]")
            && html.contains("leg_alpha2 [deg]")
            && html.contains("elbow signs")
    );
    for d in &designs {
        assert!(html.contains(&format!("<code>designs/{}.toml</code>", d.label)), "{}", d.label);
    }
}

#[test]
fn designs_of_a_foreign_layout_are_reported_not_written() {
    let r = sample_result();
    let dir = tempfile::tempdir().unwrap();
    write(&r, dir.path());
    assert_eq!(fs::read_dir(dir.path().join("designs")).unwrap().count(), 0);
    let html = fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(html.contains("not written: the parameter layout of"), "the report says why");
}
