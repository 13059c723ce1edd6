//! The built FMU loaded with the rust-fmi importer (`fmi` 0.8): the paper's impulse with
//! the same calls as fmpy's `simulate_fmu` gives the same outputs as fmpy, bit for bit.
//!
//! The FMU is packaged here from the cdylib that cargo built for this test run, so it is
//! always current; fmpy runs in the project's `.venv` (created by `.ci/setup`).

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common};
use fmi::traits::FmiImport;
use pkm_tools::package::write_fmu;
use std::path::{Path, PathBuf};

const STOP: f64 = 0.02;
const STEP: f64 = 1e-5;

fn target_dir() -> PathBuf {
    // .../target/<profile>/deps/fmu_import-<hash>
    let exe = std::env::current_exe().unwrap();
    exe.parent().unwrap().parent().unwrap().to_path_buf()
}

fn package() -> PathBuf {
    let dir = target_dir();
    let out = dir.join("fmu-import-test").join("PkmFlex.fmu");
    write_fmu(&dir.join("libpkm_flex.so"), &out, false).unwrap();
    out
}

/// Outputs at every communication point through rust-fmi, with fmpy's call sequence.
fn rust_fmi_run(fmu: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let import: Fmi2Import = fmi::import::from_path(fmu).unwrap();
    let md = import.model_description();
    let vars = &md.model_variables.variables;
    let outputs: Vec<_> = vars
        .iter()
        .filter(|v| v.causality == fmi::schema::fmi2::Causality::Output)
        .collect();
    let names = outputs.iter().map(|v| v.name.clone()).collect::<Vec<_>>();
    let out_vr: Vec<u32> = outputs.iter().map(|v| v.value_reference).collect();
    let vr = |n: &str| vars.iter().find(|v| v.name == n).unwrap().value_reference;
    let inputs: Vec<u32> = ["F_theta", "F_d", "F_tool"]
        .iter()
        .flat_map(|b| (1..=3).map(move |i| format!("{b}[{i}]")))
        .map(|n| vr(&n))
        .collect();
    let mut inst = import.instantiate_cs("rust-fmi", false, false).unwrap();
    inst.setup_experiment(Some(1e-6), 0.0, None).unwrap();
    inst.enter_initialization_mode().unwrap();
    inst.exit_initialization_mode().unwrap();
    let n = (STOP / STEP).round() as usize;
    let mut rows = Vec::with_capacity(n + 1);
    let mut values = vec![0.0; out_vr.len()];
    for k in 0..=n {
        let t = k as f64 * STEP;
        inst.get_real(&out_vr, &mut values).unwrap();
        let mut row = vec![t];
        row.extend_from_slice(&values);
        rows.push(row);
        if k == n {
            break;
        }
        // fmpy applies the right-hand value at a discontinuity of the input table.
        let on = (0.01 - 1e-12..0.0101 - 1e-12).contains(&t);
        let f = if on { [1.0, 1.0, 10.0] } else { [0.0; 3] };
        let mut u = vec![0.0; 9];
        u[6..].copy_from_slice(&f);
        inst.set_real(&inputs, &u).unwrap();
        inst.do_step(t, (k + 1) as f64 * STEP - t, true).unwrap();
    }
    inst.terminate().unwrap();
    (names, rows)
}

fn fmpy_run(fmu: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let python = root.join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run .ci/setup to create the fmpy environment",
        python.display()
    );
    let csv = fmu.with_file_name("fmpy_impulse.csv");
    let status = std::process::Command::new(&python)
        .arg(root.join("tests/fmpy/fmpy_impulse.py"))
        .arg(fmu)
        .arg(STOP.to_string())
        .arg(&csv)
        .status()
        .unwrap();
    assert!(status.success(), "fmpy failed");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect())
        .collect();
    (header[1..].to_vec(), rows)
}

#[test]
fn rust_fmi_importer_gets_the_outputs_of_fmpy() {
    let fmu = package();
    let (names, ours) = rust_fmi_run(&fmu);
    let (fmpy_names, theirs) = fmpy_run(&fmu);
    assert_eq!(names, fmpy_names);
    assert_eq!(ours.len(), theirs.len());
    for (a, b) in ours.iter().zip(&theirs) {
        assert!((a[0] - b[0]).abs() < 1e-12, "time {} vs {}", a[0], b[0]);
        for (k, (x, y)) in a[1..].iter().zip(&b[1..]).enumerate() {
            assert_eq!(
                x.to_bits(),
                y.to_bits(),
                "{} at t = {}: {x} vs {y}",
                names[k],
                a[0]
            );
        }
    }
    println!(
        "rust-fmi vs fmpy: {} points x {} outputs identical",
        ours.len(),
        names.len()
    );
}
