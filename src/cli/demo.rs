//! `polyfeat demo`: the paper's experiment with no files needed. Simulates
//! `cube_in_corner`, runs the pipeline with the embedded library, prints the table of
//! Fig. 5 (true value, our estimate and 2σ, the paper's estimate and 2σ beside) and the
//! CF sequence, and writes the model, decomposition, trace, demonstration and truth
//! into a directory.

use super::pipeline::{self, CommandError};
use super::simulate;
use crate::compare::{self, Fig5Row};
use crate::engine::report::SegmentKind;
use crate::engine::EngineConfig;
use crate::io::IoError;
use crate::output::{self, ModelFormat, OutputSet};
use crate::sim::{self, Truth};
use std::fmt::Write as _;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// The scenario the demo runs.
pub const DEMO_SCENARIO: &str = "cube_in_corner";

/// Arguments of `demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Directory to write model.json, phi.csv, trace.csv, demo.csv and truth.json into
    /// (created if missing).
    #[arg(long, value_name = "DIR", default_value = "polyfeat-demo")]
    pub out_dir: PathBuf,
    /// Seed of the simulation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

fn opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        Some(_) => "nan".into(),
        None => "-".into(),
    }
}

/// The Fig. 5 table as text.
pub fn fig5_table(rows: &[Fig5Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<5} {:<8} {:>10} {:>11} {:>9} {:>9} | {:>9} {:>11} {:>9} {:>9}",
        "param",
        "feature",
        "true",
        "estimate",
        "|error|",
        "2σ",
        "paper",
        "paper est",
        "|error|",
        "2σ"
    );
    for r in rows {
        let d = if r.mm { 2 } else { 5 };
        let feature = match &r.estimated_feature {
            Some(e) if *e != r.feature => format!("{}={e}", r.feature),
            Some(_) => r.feature.clone(),
            None => format!("{}=?", r.feature),
        };
        let unit = if r.mm { " mm" } else { "" };
        let _ = writeln!(
            s,
            "{:<5} {:<8} {:>10} {:>11} {:>9} {:>9} | {:>9} {:>11} {:>9} {:>9}{unit}",
            r.parameter,
            feature,
            opt(Some(r.truth), d),
            opt(r.estimate, d),
            opt(r.error(), d),
            opt(r.two_sigma, d),
            opt(Some(r.paper_truth), d),
            opt(Some(r.paper_estimate), d),
            opt(Some(r.paper_error()), d),
            opt(Some(r.paper_two_sigma), d),
        );
    }
    let better = rows
        .iter()
        .filter(|r| r.error().is_some_and(|e| e <= r.paper_error()))
        .count();
    let _ = writeln!(
        s,
        "{better} of {} parameters have an error no larger than the paper's.",
        rows.len()
    );
    s
}

fn truth_table(truth: &Truth) -> String {
    let mut s = String::new();
    for seg in &truth.segments {
        let kind = match seg.kind {
            sim::SegmentKind::Free => "free",
            sim::SegmentKind::Contact => "contact",
            sim::SegmentKind::Transient => "transient",
        };
        let c: Vec<String> = seg
            .contacts
            .iter()
            .map(|c| format!("v-f({}, {})", c.vertex, c.face))
            .collect();
        let _ = writeln!(
            s,
            "  {:>5}-{:<5}  {:<9}  {:<18}  {}",
            seg.start,
            seg.end,
            kind,
            seg.formation,
            c.join(" ")
        );
    }
    s
}

/// `polyfeat demo`.
pub fn run(
    a: &DemoArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<ExitCode, super::CliError> {
    match run_inner(a, out, err) {
        Ok(()) => Ok(ExitCode::SUCCESS),
        Err(e) => e.finish(err),
    }
}

fn run_inner(a: &DemoArgs, out: &mut dyn Write, _err: &mut dyn Write) -> Result<(), CommandError> {
    let dir = &a.out_dir;
    if dir.exists() && !dir.is_dir() {
        return Err(CommandError::CreateDir {
            dir: dir.clone(),
            source: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "a file of that name is in the way",
            ),
        });
    }
    std::fs::create_dir_all(dir).map_err(|source| CommandError::CreateDir {
        dir: dir.clone(),
        source,
    })?;
    let paths = [
        "model.json",
        "phi.csv",
        "trace.csv",
        "demo.csv",
        "truth.json",
    ]
    .map(|f| dir.join(f));
    for p in &paths {
        output::check_writable(p)?;
    }
    let lib = pipeline::load_library(None)?;
    let cfg = EngineConfig::from_library(&lib);
    let sim = simulate::simulate_named(DEMO_SCENARIO, a.seed, None, None)?;
    let demo_path = &paths[3];
    let res = pipeline::run_engine(&lib, &cfg, &sim.samples, demo_path)?;
    let mut set = OutputSet::new();
    pipeline::stage_outputs(
        &mut set,
        &res,
        Some((&paths[0], ModelFormat::Json)),
        Some(&paths[1]),
        Some(&paths[2]),
    )?;
    set.commit()?;
    simulate::write_simulation(&sim, DEMO_SCENARIO, a.seed, &paths[3], Some(&paths[4]))?;

    let model = &res.model;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "polyfeat demo: scenario `{DEMO_SCENARIO}` (seed {}), {} samples at {} Hz, library `{}`, no manual input\n",
        a.seed,
        sim.samples.len(),
        sim.truth.rate_hz,
        model.library
    );
    let _ = writeln!(s, "True segments (simulator):");
    s.push_str(&truth_table(&sim.truth));
    let _ = writeln!(
        s,
        "\nRecognised contact formations and selected hypotheses (Table I names):"
    );
    s.push_str(&pipeline::segment_table(model));
    // The engine starts a CF where the SNIS window that detected it began.
    let seen = compare::transitions_seen(model, &sim.truth, cfg.snis_window);
    let _ = writeln!(
        s,
        "\nTransitions: true first sample → first recognised CF change with the true number of contacts:"
    );
    for (t, r) in &seen.transitions {
        let shown = match r {
            Some(b) => format!("{b:>5} ({:+})", *b as i64 - *t as i64),
            None => "missed".to_string(),
        };
        let _ = writeln!(s, "  {t:>5} → {shown}");
    }
    let spurious: Vec<String> = seen.spurious.iter().map(|v| v.to_string()).collect();
    let _ = writeln!(
        s,
        "Spurious CF changes (no true transition): {}",
        if spurious.is_empty() {
            "none".to_string()
        } else {
            spurious.join(", ")
        }
    );
    let mut contact_params: Vec<String> = Vec::new();
    let mut last: Option<(&str, &str)> = None;
    for g in model
        .segments
        .iter()
        .filter(|g| g.kind == SegmentKind::Contact)
    {
        let key = (g.formation.as_str(), g.hypothesis.as_str());
        if last != Some(key) {
            contact_params.push(g.parameters.to_string());
        }
        last = Some(key);
    }
    let _ = writeln!(
        s,
        "Parameter counts of the recognised CFs (repeats across transients merged): {} (paper, V-B: 7, 8, 10, 15 for CF1–CF4)",
        contact_params.join(", ")
    );
    let _ = writeln!(
        s,
        "\nFig. 5: final estimates (faces in {{w}}, vertices in {{g}}; lengths in mm). `f2=f3` means the true f2 was estimated as f3.\n\
         The paper's columns are its own experiment; where its real value differs from the simulator's (px2), compare the errors."
    );
    s.push_str(&fig5_table(&compare::fig5_rows(model, &sim.truth)));
    let _ = writeln!(s, "\nWrote:");
    for p in &paths {
        let _ = writeln!(s, "  {}", p.display());
    }
    let _ = writeln!(
        s,
        "Re-run the pipeline on the files with: polyfeat run {} --out model.json",
        paths[3].display()
    );
    out.write_all(s.as_bytes()).map_err(|e| IoError::Write {
        path: "<stdout>".into(),
        source: e,
    })?;
    Ok(())
}
