//! The `polyfeat` command line (clap derive). Subcommands: `check` (validate
//! libraries, rustc-like or JSON diagnostics), `graph` (the transition graph as
//! text or Graphviz DOT), `run` (a demonstration in, a feature model out), `simulate`
//! (write a simulator scenario) and `demo` (the paper's experiment, no files needed).
//! This is the only module that writes to stdout/stderr.

mod demo;
mod pipeline;
mod simulate;

pub use demo::{fig5_table, DemoArgs, DEMO_SCENARIO};
pub use pipeline::{
    load_library as load_cli_library, min_samples, summary, CommandError, ModelFormatArg, RunArgs,
    DEFAULT_LIBRARY, DEFAULT_LIBRARY_NAME, PROGRESS_MIN_SAMPLES,
};
pub use simulate::SimulateArgs;

use crate::compile::{self, LoadFailure};
use crate::diag::{Diagnostic, SourceFile};
use crate::library::{self, LoadOptions};
use clap::{Parser, Subcommand, ValueEnum};
use std::ffi::OsString;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Exit code: success.
pub const EXIT_OK: u8 = 0;
/// Exit code: the input has errors.
pub const EXIT_ERRORS: u8 = 1;
/// Exit code: the input could not be read or is invalid, an output cannot be written,
/// or a usage error.
pub const EXIT_UNREADABLE: u8 = 2;
/// Exit code: the engine or the simulator failed on valid input.
pub const EXIT_ENGINE: u8 = 3;

/// Incremental polyhedral feature models from force-controlled demonstrations.
#[derive(Debug, Parser)]
#[command(name = "polyfeat", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Parse and validate hypothesis libraries (exit 0 clean, 1 errors, 2 unreadable).
    Check(CheckArgs),
    /// Print the transition graph of a library.
    Graph(GraphArgs),
    /// Build a feature model from a demonstration (exit 0 ok, 2 bad input, 3 engine failure).
    Run(RunArgs),
    /// Write a simulated demonstration (and its ground truth).
    Simulate(SimulateArgs),
    /// Simulate the paper's cube-in-corner experiment, run it, compare with Fig. 5.
    Demo(DemoArgs),
}

/// Output format of `check`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// rustc-like text on stderr.
    Text,
    /// One JSON document on stdout.
    Json,
}

/// Arguments of `check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Library files (RON).
    #[arg(required = true, value_name = "LIBRARY")]
    pub libraries: Vec<PathBuf>,
    /// Diagnostic format.
    #[arg(long, value_enum, default_value_t = Format::Text)]
    pub format: Format,
    /// Largest accepted file size in bytes.
    #[arg(long, default_value_t = LoadOptions::default().max_bytes)]
    pub max_bytes: u64,
}

/// Arguments of `graph`.
#[derive(Debug, clap::Args)]
pub struct GraphArgs {
    /// Library file (RON).
    #[arg(value_name = "LIBRARY")]
    pub library: PathBuf,
    /// Print Graphviz DOT instead of text.
    #[arg(long)]
    pub dot: bool,
}

/// Errors of the command line itself (not of the inputs, which are diagnostics).
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad arguments.
    #[error("{0}")]
    Usage(#[from] clap::Error),
    /// Writing to stdout/stderr failed.
    #[error("cannot write output: {0}")]
    Output(#[from] std::io::Error),
}

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> u8 {
        EXIT_UNREADABLE
    }
}

/// Parse the process arguments and run.
///
/// The standard streams are locked per write, not for the whole run: a lock held by
/// this thread would block every other thread that writes to stderr (the panic
/// message of a worker thread of the engine's parallel evaluations), and the run
/// would hang instead of failing.
pub fn run() -> Result<ExitCode, CliError> {
    run_with(
        std::env::args_os(),
        &mut std::io::stdout(),
        &mut std::io::stderr(),
    )
}

/// Run with explicit arguments and output streams (testable).
pub fn run_with<I, T>(
    args: I,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<ExitCode, CliError>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                write!(out, "{}", e.render())?;
                return Ok(ExitCode::SUCCESS);
            }
            return Err(CliError::Usage(e));
        }
    };
    match cli.command {
        Command::Check(a) => check(&a, out, err),
        Command::Graph(a) => graph(&a, out, err),
        Command::Run(a) => pipeline::run(&a, out, err),
        Command::Simulate(a) => simulate::run(&a, out, err),
        Command::Demo(a) => demo::run(&a, out, err),
    }
}

fn check(a: &CheckArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<ExitCode, CliError> {
    let opts = LoadOptions {
        max_bytes: a.max_bytes,
        ..LoadOptions::default()
    };
    let mut code = EXIT_OK;
    let mut json_files = Vec::new();
    let (mut n_err, mut n_warn) = (0usize, 0usize);
    for path in &a.libraries {
        let shown = path.display().to_string();
        let (src, diags) = match library::read_source(path, &opts) {
            Ok(src) => {
                let rep = compile::check_source(src, &opts);
                (Some(rep.source), rep.diagnostics)
            }
            Err(e) => {
                code = EXIT_UNREADABLE;
                (None, vec![e.diagnostic(&shown)])
            }
        };
        let errors = diags.iter().filter(|d| d.is_error()).count();
        n_err += errors;
        n_warn += diags.len() - errors;
        if errors > 0 && code == EXIT_OK {
            code = EXIT_ERRORS;
        }
        match a.format {
            Format::Text => {
                for d in &diags {
                    writeln!(err, "{}", d.render(src.as_ref()))?;
                }
            }
            Format::Json => {
                json_files.push(serde_json::json!({
                    "file": shown,
                    "errors": errors,
                    "warnings": diags.len() - errors,
                    "diagnostics": diags.iter().map(|d| d.to_json(src.as_ref())).collect::<Vec<_>>(),
                }));
            }
        }
    }
    match a.format {
        Format::Text => {
            let n = a.libraries.len();
            let status = if n_err == 0 { "ok" } else { "failed" };
            writeln!(
                err,
                "check {status}: {n} librar{}, {n_err} error{}, {n_warn} warning{}",
                if n == 1 { "y" } else { "ies" },
                if n_err == 1 { "" } else { "s" },
                if n_warn == 1 { "" } else { "s" }
            )?;
        }
        Format::Json => {
            let doc = serde_json::json!({
                "files": json_files,
                "errors": n_err,
                "warnings": n_warn,
            });
            writeln!(
                out,
                "{}",
                serde_json::to_string_pretty(&doc).unwrap_or_default()
            )?;
        }
    }
    Ok(ExitCode::from(code))
}

fn render_all(
    err: &mut dyn Write,
    src: Option<&SourceFile>,
    diags: &[Diagnostic],
) -> std::io::Result<()> {
    for d in diags {
        writeln!(err, "{}", d.render(src))?;
    }
    Ok(())
}

fn graph(a: &GraphArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<ExitCode, CliError> {
    let opts = LoadOptions::default();
    match compile::load_library(&a.library, &opts) {
        Ok(cl) => {
            let text = if a.dot {
                compile::graph_dot(&cl)
            } else {
                compile::graph_text(&cl)
            };
            write!(out, "{text}")?;
            Ok(ExitCode::SUCCESS)
        }
        Err(LoadFailure::Unreadable(e)) => {
            render_all(err, None, &[e.diagnostic(&a.library.display().to_string())])?;
            Ok(ExitCode::from(EXIT_UNREADABLE))
        }
        Err(LoadFailure::Invalid { file, diagnostics }) => {
            render_all(err, Some(&file), &diagnostics)?;
            Ok(ExitCode::from(EXIT_ERRORS))
        }
    }
}
