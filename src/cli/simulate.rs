//! `polyfeat simulate`: write a built-in scenario of the ground-truth simulator as a
//! demonstration CSV, with its ground truth as JSON.

use super::pipeline::CommandError;
use crate::io::{self, IoError};
use crate::output;
use crate::sim::{self, Simulation};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// List the scenarios and exit.
    #[arg(long)]
    pub list: bool,
    /// Scenario name (see --list).
    #[arg(long, value_name = "NAME", required_unless_present = "list")]
    pub scenario: Option<String>,
    /// Seed of the excitation, force profiles, impacts and noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the demonstration CSV here.
    #[arg(long, value_name = "DEMO.csv", required_unless_present = "list")]
    pub out: Option<PathBuf>,
    /// Write the ground truth (geometry, segments, noiseless signals) here as JSON.
    #[arg(long, value_name = "TRUTH.json")]
    pub truth: Option<PathBuf>,
    /// The sensor's noise instead of the scenario's, `FORCE,TORQUE,POSITION,ORIENTATION`
    /// in N, N·m, m, rad (as `run --sensor-noise`).
    #[arg(long, value_name = "F,T,P,O", value_parser = super::pipeline::parse_sensor_noise)]
    pub sensor_noise: Option<sim::Noise>,
    /// Sample the scenario at this rate (Hz) instead of its own: the same motion in
    /// time, more or fewer samples.
    #[arg(long, value_name = "HZ", value_parser = parse_rate)]
    pub rate: Option<f64>,
}

/// `--rate`: a positive, finite number of Hz.
fn parse_rate(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        Ok(x) => Err(format!(
            "the sampling rate must be a positive number of Hz, found {x}"
        )),
        Err(_) => Err(format!("the sampling rate `{s}` is not a number of Hz")),
    }
}

/// Simulate a built-in scenario by name.
pub fn simulate_named(
    name: &str,
    seed: u64,
    noise: Option<&sim::Noise>,
    rate_hz: Option<f64>,
) -> Result<Simulation, CommandError> {
    let mut sc = sim::scenario(name).ok_or_else(|| CommandError::UnknownScenario {
        name: name.to_string(),
        suggestion: crate::diag::did_you_mean(name, sim::scenario_names().iter().copied()),
    })?;
    let sim_error = |source| CommandError::Sim {
        scenario: name.to_string(),
        source,
    };
    if let Some(n) = noise {
        sc = sc.with_noise(*n);
    }
    if let Some(r) = rate_hz {
        sc = sc.at_rate(r).map_err(sim_error)?;
    }
    sim::simulate(&sc, seed).map_err(sim_error)
}

/// The comment lines written above the CSV header.
pub fn csv_comments(name: &str, seed: u64, rate_hz: f64) -> Vec<String> {
    let sc = sim::scenario(name);
    let rate = match &sc {
        Some(s) if s.rate_hz != rate_hz => format!(" --rate {rate_hz}"),
        _ => String::new(),
    };
    let description = sc.map(|s| s.description).unwrap_or_default();
    vec![
        format!("polyfeat simulate --scenario {name} --seed {seed}{rate}"),
        description,
        "SI units; pose x_w = R x_g + t, quaternion w-first; wrench exerted by the environment on the object, in {g}, about the gripper origin".to_string(),
    ]
}

/// Write a simulation: the CSV and, optionally, the truth. Both destinations are checked
/// before anything is written.
pub fn write_simulation(
    sim: &Simulation,
    name: &str,
    seed: u64,
    csv: &Path,
    truth: Option<&Path>,
) -> Result<(), CommandError> {
    output::check_writable(csv)?;
    let truth_doc = match truth {
        Some(p) => {
            output::check_writable(p)?;
            let mut s =
                serde_json::to_string_pretty(&sim.truth).map_err(output::OutputError::from)?;
            s.push('\n');
            Some((p, s))
        }
        None => None,
    };
    io::write_demonstration(
        csv,
        &sim.samples,
        &csv_comments(name, seed, sim.truth.rate_hz),
    )?;
    if let Some((p, s)) = truth_doc {
        io::atomic_write(p, s.as_bytes())?;
    }
    Ok(())
}

/// `polyfeat simulate`.
pub fn run(
    a: &SimulateArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<ExitCode, super::CliError> {
    match run_inner(a, out) {
        Ok(()) => Ok(ExitCode::SUCCESS),
        Err(e) => e.finish(err),
    }
}

fn run_inner(a: &SimulateArgs, out: &mut dyn Write) -> Result<(), CommandError> {
    let stdio = |e: std::io::Error| IoError::Write {
        path: "<stdout>".into(),
        source: e,
    };
    if a.list {
        for name in sim::scenario_names() {
            let sc = sim::scenario(name);
            let (n, d) = sc
                .map(|s| (s.total_samples(), s.description))
                .unwrap_or_default();
            writeln!(out, "{name:<16} {n:>5} samples  {d}").map_err(stdio)?;
        }
        return Ok(());
    }
    let name = a
        .scenario
        .as_deref()
        .ok_or(CommandError::MissingArgument("--scenario"))?;
    let csv = a
        .out
        .as_deref()
        .ok_or(CommandError::MissingArgument("--out"))?;
    // Check the destinations before the simulation runs.
    output::check_writable(csv)?;
    if let Some(t) = &a.truth {
        output::check_writable(t)?;
    }
    let sim = simulate_named(name, a.seed, a.sensor_noise.as_ref(), a.rate)?;
    write_simulation(&sim, name, a.seed, csv, a.truth.as_deref())?;
    let contacts = sim.truth.contact_segments().count();
    writeln!(
        out,
        "{name} (seed {}): {} samples, {} contact segment(s), {} transition(s); wrote {}{}",
        a.seed,
        sim.samples.len(),
        contacts,
        sim.truth.transitions().len(),
        csv.display(),
        a.truth
            .as_ref()
            .map(|t| format!(" and {}", t.display()))
            .unwrap_or_default()
    )
    .map_err(stdio)?;
    Ok(())
}
