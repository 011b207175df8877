//! `polyfeat run`: a demonstration in, a feature model out (IV-C, steps 1–5, with no
//! manual input), plus the shared plumbing of `run`, `simulate` and `demo`: the
//! embedded default library, the error type with its exit codes, warnings, the progress
//! bar and the text summary.

use super::{EXIT_ENGINE, EXIT_UNREADABLE};
use crate::compile::{self, CompiledLibrary, LoadFailure};
use crate::diag::{Diagnostic, SourceFile};
use crate::engine::report::{ModelReport, RunOutput, SegmentKind, SegmentReport};
use crate::engine::{self, EngineConfig, EngineError};
use crate::geometry::Sample;
use crate::io::{self, IoError, IoWarning};
use crate::library::LoadOptions;
use crate::output::{self, ModelFormat, OutputError, OutputSet};
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The shipped cube-in-corner library, embedded so that `run` and `demo` work from any
/// directory.
pub const DEFAULT_LIBRARY: &str = include_str!("../../library/polyhedral.ron");
/// The name the embedded library's diagnostics are shown under.
pub const DEFAULT_LIBRARY_NAME: &str = "library/polyhedral.ron (embedded)";
/// Inputs with at least this many samples get a progress bar (when stderr is a
/// terminal).
pub const PROGRESS_MIN_SAMPLES: usize = 2000;

/// Model file format given on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ModelFormatArg {
    /// JSON.
    Json,
    /// RON.
    Ron,
}

/// `run --friction-at-rest`: the friction of a contact whose sliding direction is
/// not known.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum FrictionAtRestArg {
    /// Magnitude `μ φ` in an unknown direction (the default).
    #[default]
    Circle,
    /// Static friction anywhere in `|f| ≤ μ φ`, with a face's loads capped by the
    /// measured force: gains found sooner, the walls less accurate (README).
    Disk,
}

/// `run --decide-after-transient`: which transients put the gains to a decision where
/// the SNIS is quiet ([`crate::engine::TransientDecision`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum TransientDecisionArg {
    /// Those after which the contacts stand still (the default).
    #[default]
    Rest,
    /// None: the SNIS alone.
    Never,
    /// Every transient.
    Always,
}

/// Arguments of `run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Demonstration CSV (header t,x,y,z,qw,qx,qy,qz,fx,fy,fz,tx,ty,tz).
    #[arg(value_name = "DEMO.csv")]
    pub demo: PathBuf,
    /// Hypothesis library (RON); default: the embedded library/polyhedral.ron.
    #[arg(long, value_name = "LIBRARY")]
    pub library: Option<PathBuf>,
    /// Write the feature model here (`-` for stdout; the summary then goes to stderr).
    #[arg(long, value_name = "MODEL")]
    pub out: Option<PathBuf>,
    /// Model format; default from the extension of --out (`.ron` → RON, else JSON).
    #[arg(long, value_enum)]
    pub format: Option<ModelFormatArg>,
    /// Write the force decomposition (eq. 30) here, one row per sample.
    #[arg(long, value_name = "PHI.csv")]
    pub decomposition: Option<PathBuf>,
    /// Write the consistency trace (NIS, SNIS, transient statistic) here.
    #[arg(long, value_name = "TRACE.csv")]
    pub trace: Option<PathBuf>,
    /// The sensor's noise: `auto` (default: read off the demonstration, taken where it
    /// is more than twice the paper's sensor), `paper` (0.1,0.01,1e-4,5e-4), or the
    /// standard deviations `FORCE,TORQUE,POSITION,ORIENTATION` in N, N·m, m, rad. The
    /// filter adds to it the model errors of the library's noise factors.
    #[arg(long, value_name = "auto|paper|F,T,P,O", default_value = "auto", value_parser = parse_sensor_noise_arg)]
    pub sensor_noise: SensorNoiseArg,
    /// Turn off one of the library's assumptions (repeatable; the shipped library's are
    /// `box` and `wall`): the hypotheses that rely on it are not compared. For an object
    /// known not to be a box, `--without-assumption box`: a box hypothesis on a
    /// direction the motion does not excite cannot be refuted by the data, and its
    /// reduction would then be taken for knowledge.
    #[arg(long = "without-assumption", value_name = "NAME")]
    pub without_assumption: Vec<String>,
    /// The friction of a contact whose sliding direction is not known (standing still,
    /// or too slow for its travel to show): `circle` (default), magnitude μφ in an
    /// unknown direction; `disk`, static friction anywhere in |f| ≤ μφ with a face's
    /// loads capped by the measured force. The disk finds contact gains sooner (the
    /// cube: 555 instead of 512 of 600 within 6 samples) but estimates the walls worse
    /// and raises spurious changes on a noisy sensor (README).
    #[arg(long, value_enum, default_value_t = FrictionAtRestArg::Circle)]
    pub friction_at_rest: FrictionAtRestArg,
    /// Which transients put the contact gains to a decision even where the SNIS is
    /// quiet: `rest` (default), those after which the contacts stand still, where a
    /// gained contact's push is within the static friction of the others and the
    /// SNIS would see it only once sliding begins; `never`, the SNIS alone; `always`,
    /// every transient (slower, more spurious changes: README).
    #[arg(long, value_enum, default_value_t = TransientDecisionArg::Rest)]
    pub decide_after_transient: TransientDecisionArg,
}

/// `run --sensor-noise`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SensorNoiseArg {
    /// Read off the demonstration ([`engine::noise`]).
    Auto,
    /// The paper's sensor (V-A).
    Paper,
    /// As given.
    Given(crate::sim::Noise),
}

/// An estimate more than this many times the paper's sensor is taken by
/// `--sensor-noise auto` ([`engine::noise::assumed_noise`]).
pub const AUTO_NOISE_FACTOR: f64 = 2.0;

/// `auto`, `paper`, or [`parse_sensor_noise`]'s four numbers.
pub fn parse_sensor_noise_arg(s: &str) -> Result<SensorNoiseArg, String> {
    match s.trim() {
        "auto" => Ok(SensorNoiseArg::Auto),
        "paper" => Ok(SensorNoiseArg::Paper),
        other => parse_sensor_noise(other)
            .map(SensorNoiseArg::Given)
            .map_err(|e| format!("{e}; or `auto` (read off the demonstration) or `paper`")),
    }
}

/// The sensor noise `run` assumes, and the line of the summary that says where it
/// comes from.
pub fn resolve_sensor_noise(
    arg: SensorNoiseArg,
    samples: &[Sample],
) -> (crate::sim::Noise, String) {
    let paper = crate::sim::Noise::default();
    let show = |n: &crate::sim::Noise| {
        format!(
            "force {:.3} N, torque {:.4} N·m, position {:.3} mm, orientation {:.2} mrad",
            n.force,
            n.torque,
            1e3 * n.position,
            1e3 * n.orientation
        )
    };
    match arg {
        SensorNoiseArg::Given(n) => (n, format!("sensor noise (given): {}", show(&n))),
        SensorNoiseArg::Paper => (paper, format!("sensor noise (the paper's): {}", show(&paper))),
        SensorNoiseArg::Auto => match engine::noise::estimate_sensor_noise(samples) {
            None => (
                paper,
                format!(
                    "sensor noise: the paper's ({}); too few samples to read it off the demonstration",
                    show(&paper)
                ),
            ),
            Some(e) => {
                let (n, taken) =
                    engine::noise::assumed_noise(&e.noise, &paper, AUTO_NOISE_FACTOR);
                let names = ["force", "torque", "position", "orientation"];
                let took: Vec<&str> = names
                    .iter()
                    .zip(taken)
                    .filter(|(_, t)| *t)
                    .map(|(n, _)| *n)
                    .collect();
                let used = if took.is_empty() {
                    format!("within {AUTO_NOISE_FACTOR}× of the paper's sensor, which is used")
                } else if took.len() == names.len() {
                    format!(
                        "used (over {AUTO_NOISE_FACTOR}× the paper's sensor); --sensor-noise overrides"
                    )
                } else {
                    format!(
                        "used for {} (over {AUTO_NOISE_FACTOR}× the paper's), the paper's for the rest; --sensor-noise overrides",
                        took.join(", ")
                    )
                };
                (
                    n,
                    format!(
                        "sensor noise read off the demonstration (fourth differences): {}; {used}",
                        show(&e.noise)
                    ),
                )
            }
        },
    }
}

/// `FORCE,TORQUE,POSITION,ORIENTATION`: four positive numbers in N, N·m, m, rad.
pub fn parse_sensor_noise(s: &str) -> Result<crate::sim::Noise, String> {
    const NAMES: [&str; 4] = [
        "force (N)",
        "torque (N·m)",
        "position (m)",
        "orientation (rad)",
    ];
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 4 {
        return Err(format!(
            "expected four standard deviations FORCE,TORQUE,POSITION,ORIENTATION (N, N·m, m, rad), e.g. 0.1,0.01,1e-4,5e-4; found {} value(s)",
            parts.len()
        ));
    }
    let mut v = [0.0; 4];
    for (i, (p, name)) in parts.iter().zip(NAMES).enumerate() {
        v[i] = match p.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => x,
            Ok(x) => {
                return Err(format!(
                    "the {name} standard deviation must be positive and finite, found {x}"
                ))
            }
            Err(_) => {
                return Err(format!(
                    "the {name} standard deviation `{p}` is not a number"
                ))
            }
        };
    }
    Ok(crate::sim::Noise {
        force: v[0],
        torque: v[1],
        position: v[2],
        orientation: v[3],
    })
}

/// Why a command failed. Every variant is shown with the file and position it is
/// about and maps to an exit code ([`CommandError::exit_code`]).
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// A file could not be read or written, or its content is invalid.
    #[error(transparent)]
    Io(#[from] IoError),
    /// The library could not be read.
    #[error("cannot load library `{file}`")]
    LibraryUnreadable {
        /// The file as given.
        file: String,
        /// Its diagnostic.
        diagnostic: Box<Diagnostic>,
    },
    /// The library fails `polyfeat check`.
    #[error("library `{}` fails `polyfeat check` ({} error(s)); fix it, or run `polyfeat check {}` for the same report", .file.name, .diagnostics.iter().filter(|d| d.is_error()).count(), .file.name)]
    LibraryInvalid {
        /// Its source.
        file: Box<SourceFile>,
        /// Its diagnostics.
        diagnostics: Vec<Diagnostic>,
    },
    /// The pipeline failed.
    #[error("the pipeline failed on `{}`: {source}", demo.display())]
    Engine {
        /// The demonstration.
        demo: PathBuf,
        /// The engine's error.
        source: EngineError,
    },
    /// An output could not be formatted.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// `run --without-assumption` named an assumption the library does not declare.
    #[error("library `{library}` declares no assumption {}{}; it declares: {}", names.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", "), suggestion.as_ref().map(|s| format!(" (did you mean `{s}`?)")).unwrap_or_default(), if declared.is_empty() { "none".to_string() } else { declared.join(", ") })]
    UnknownAssumption {
        /// The library.
        library: String,
        /// The names given that it does not declare.
        names: Vec<String>,
        /// The closest declared name to the first of them.
        suggestion: Option<String>,
        /// The assumptions it declares.
        declared: Vec<String>,
    },
    /// `simulate` was given an unknown scenario.
    #[error("unknown scenario `{name}`{}; `polyfeat simulate --list` lists them", suggestion.as_ref().map(|s| format!(" (did you mean `{s}`?)")).unwrap_or_default())]
    UnknownScenario {
        /// The name given.
        name: String,
        /// The closest known name.
        suggestion: Option<String>,
    },
    /// `simulate` was called without a scenario or an output.
    #[error(
        "missing `{0}`: `polyfeat simulate --scenario NAME --seed S --out DEMO.csv` (or `--list`)"
    )]
    MissingArgument(&'static str),
    /// The simulator failed.
    #[error("the simulator failed on scenario `{scenario}`: {source}")]
    Sim {
        /// Scenario name.
        scenario: String,
        /// The simulator's error.
        source: crate::sim::SimError,
    },
    /// The output directory of `demo` could not be created.
    #[error("cannot create the directory `{}`: {source}", dir.display())]
    CreateDir {
        /// The directory.
        dir: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

impl CommandError {
    /// The process exit code: 2 for bad input or an unwritable output, 3 when the
    /// engine or the simulator fails on valid input.
    pub fn exit_code(&self) -> u8 {
        match self {
            CommandError::Engine { .. } | CommandError::Sim { .. } => EXIT_ENGINE,
            _ => EXIT_UNREADABLE,
        }
    }

    /// Show the error on `err`, with the library diagnostics where there are some.
    pub fn report(&self, err: &mut dyn Write) -> std::io::Result<()> {
        match self {
            CommandError::LibraryUnreadable { diagnostic, .. } => {
                writeln!(err, "{}", diagnostic.render(None))?;
            }
            CommandError::LibraryInvalid { file, diagnostics } => {
                for d in diagnostics {
                    writeln!(err, "{}", d.render(Some(file)))?;
                }
            }
            _ => {}
        }
        writeln!(err, "error: {self}")
    }

    /// Report and turn into an exit code.
    pub fn finish(self, err: &mut dyn Write) -> Result<ExitCode, super::CliError> {
        self.report(err)?;
        Ok(ExitCode::from(self.exit_code()))
    }
}

/// Load `path`, or the embedded default library when `None`.
pub fn load_library(path: Option<&Path>) -> Result<CompiledLibrary, CommandError> {
    let opts = LoadOptions::default();
    let res = match path {
        Some(p) => compile::load_library(p, &opts),
        None => compile::load_library_source(
            SourceFile::new(DEFAULT_LIBRARY_NAME, DEFAULT_LIBRARY),
            &opts,
        ),
    };
    let shown = path
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| DEFAULT_LIBRARY_NAME.to_string());
    res.map_err(|e| match e {
        LoadFailure::Unreadable(e) => CommandError::LibraryUnreadable {
            diagnostic: Box::new(e.diagnostic(&shown)),
            file: shown,
        },
        LoadFailure::Invalid { file, diagnostics } => CommandError::LibraryInvalid {
            file: Box::new(file),
            diagnostics,
        },
    })
}

/// The fewest samples a demonstration must have: one full SNIS window and one full
/// transient window.
pub fn min_samples(cfg: &EngineConfig) -> usize {
    (cfg.snis_window + cfg.transient_window).max(2)
}

/// Show the reader's warnings.
pub fn show_warnings(err: &mut dyn Write, warnings: &[IoWarning]) -> std::io::Result<()> {
    for w in warnings {
        writeln!(err, "warning: {w}")?;
    }
    Ok(())
}

/// How many times the sensor noise the filter was told the free-space wrench may
/// scatter before `run` warns.
const NOISE_WARNING_RATIO: f64 = 3.0;

/// A warning when the wrench of the demonstration's free space (where it is the
/// sensor's noise alone) scatters far more than the sensor noise the filter assumes:
/// the SNIS then fires on noise; `--sensor-noise` tells the filter.
pub fn noise_warning(
    model: &ModelReport,
    samples: &[Sample],
    cfg: &EngineConfig,
    demo: &Path,
) -> Option<String> {
    let sc = engine::report::free_space_scatter(model, samples, 20)?;
    let told = |r: std::ops::Range<usize>| {
        r.map(|i| cfg.sensor_noise.wrench[(i, i)].max(0.0).sqrt())
            .fold(0.0, f64::max)
    };
    let (f0, t0) = (told(0..3), told(3..6));
    let (rf, rt) = (sc.force / f0, sc.torque / t0);
    (rf > NOISE_WARNING_RATIO || rt > NOISE_WARNING_RATIO).then(|| {
        format!(
            "warning: {}: in free space (samples {}-{}) the wrench scatters {:.3} N and {:.4} N·m, {:.1}× and {:.1}× the sensor noise assumed ({} N, {} N·m); give the sensor's noise with --sensor-noise auto (read off the demonstration) or FORCE,TORQUE,POSITION,ORIENTATION",
            demo.display(),
            sc.start,
            sc.end,
            sc.force,
            sc.torque,
            rf,
            rt,
            f0,
            t0
        )
    })
}

/// Run the engine, with a progress bar on stderr for long inputs when stderr is a
/// terminal.
pub fn run_engine(
    lib: &CompiledLibrary,
    cfg: &EngineConfig,
    samples: &[Sample],
    demo: &Path,
) -> Result<RunOutput, CommandError> {
    use std::io::IsTerminal;
    let bar =
        (samples.len() >= PROGRESS_MIN_SAMPLES && std::io::stderr().is_terminal()).then(|| {
            let pb = indicatif::ProgressBar::with_draw_target(
                Some(samples.len() as u64),
                indicatif::ProgressDrawTarget::stderr(),
            );
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{spinner} {bar:40} {pos}/{len} samples ({elapsed}, ~{eta} left)",
            ) {
                pb.set_style(style);
            }
            pb
        });
    let mut tick = |k: usize| {
        if let Some(pb) = &bar {
            pb.set_position(k as u64);
        }
    };
    let res = engine::run(lib, cfg, samples, &mut tick);
    if let Some(pb) = &bar {
        pb.finish_and_clear();
    }
    res.map_err(|source| CommandError::Engine {
        demo: demo.to_path_buf(),
        source,
    })
}

/// Add the requested outputs of one run to `set`.
pub fn stage_outputs(
    set: &mut OutputSet,
    out: &RunOutput,
    model: Option<(&Path, ModelFormat)>,
    decomposition: Option<&Path>,
    trace: Option<&Path>,
) -> Result<(), CommandError> {
    if let Some((p, f)) = model {
        set.add(p, output::model_document(&out.model, f)?);
    }
    if let Some(p) = decomposition {
        set.add(p, output::decomposition_csv(&out.decomposition));
    }
    if let Some(p) = trace {
        set.add(p, output::trace_csv(&out.trace));
    }
    Ok(())
}

fn mm(x: f64) -> String {
    format!("{:.2}", x * 1000.0)
}

fn two_sigma(cov: &[Vec<f64>], i: usize) -> f64 {
    cov.get(i)
        .and_then(|r| r.get(i))
        .map(|v| 2.0 * v.max(0.0).sqrt())
        .unwrap_or(f64::NAN)
}

/// The segment table: the CF sequence with sample ranges, selected hypothesis and
/// parameter count (columns sized to their content). Transients (eq. 24 fires after
/// a contact change, and inside a CF at an onset or reversal of sliding friction) do
/// not split a row: a row spans the segments of one CF with one hypothesis and counts
/// the transients between them; one between two different rows has its own. The
/// model file lists every segment.
pub fn segment_table(model: &ModelReport) -> String {
    // (first segment, last segment, transients inside) per row.
    let mut runs: Vec<(usize, usize, usize)> = Vec::new();
    let same = |a: &SegmentReport, b: &SegmentReport| {
        a.kind == b.kind
            && a.formation == b.formation
            && a.hypothesis == b.hypothesis
            && a.parameters == b.parameters
            && a.contacts == b.contacts
    };
    let segs = &model.segments;
    let mut i = 0;
    while i < segs.len() {
        if segs[i].kind == SegmentKind::Transient {
            runs.push((i, i, 0));
            i += 1;
            continue;
        }
        let (first, mut last, mut inside) = (i, i, 0);
        let mut j = i + 1;
        loop {
            let mut k = j;
            while k < segs.len() && segs[k].kind == SegmentKind::Transient {
                k += 1;
            }
            if k > j && k < segs.len() && same(&segs[first], &segs[k]) {
                inside += k - j;
                last = k;
                j = k + 1;
            } else {
                break;
            }
        }
        runs.push((first, last, inside));
        i = last + 1;
    }
    let rows: Vec<[String; 7]> = runs
        .iter()
        .map(|&(a, b, inside)| {
            let seg = &segs[a];
            let kind = match seg.kind {
                SegmentKind::Free => "free",
                SegmentKind::Contact => "contact",
                SegmentKind::Transient => "transient",
            };
            let contacts: Vec<String> = seg
                .contacts
                .iter()
                .map(|c| format!("{}({}, {})", c.ty, c.vertex, c.face))
                .collect();
            let hyp = if seg.hypothesis.is_empty() {
                "-".to_string()
            } else if seg.assumptions.is_empty() {
                seg.hypothesis.clone()
            } else {
                format!(
                    "{} [assumes {}]",
                    seg.hypothesis,
                    seg.assumptions.join(", ")
                )
            };
            [
                format!("{}-{}", seg.start, segs[b].end),
                kind.to_string(),
                seg.formation.clone(),
                seg.parameters.to_string(),
                if inside > 0 {
                    inside.to_string()
                } else {
                    String::new()
                },
                contacts.join(" "),
                hyp,
            ]
        })
        .collect();
    let head = [
        "samples",
        "kind",
        "formation",
        "params",
        "transients",
        "contacts",
        "hypothesis",
    ];
    let mut w = head.map(|h| h.chars().count());
    for r in &rows {
        for (i, c) in r.iter().enumerate() {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let mut s = String::new();
    let line = |s: &mut String, r: [&str; 7]| {
        let _ = writeln!(
            s,
            "  {:>w0$}  {:<w1$}  {:<w2$}  {:>w3$}  {:>w4$}  {:<w5$}  {}",
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            r[5],
            r[6],
            w0 = w[0],
            w1 = w[1],
            w2 = w[2],
            w3 = w[3],
            w4 = w[4],
            w5 = w[5]
        );
    };
    line(&mut s, head);
    for r in &rows {
        line(&mut s, [&r[0], &r[1], &r[2], &r[3], &r[4], &r[5], &r[6]]);
    }
    s
}

/// The final features with their 2σ (lengths in mm).
pub fn feature_table(model: &ModelReport) -> String {
    let mut s = String::new();
    for f in &model.environment_faces {
        let _ = writeln!(
            s,
            "  {:<4} face   n = ({:.5} ±{:.5}, {:.5} ±{:.5}, {:.5} ±{:.5})  d = {} ±{} mm",
            f.id,
            f.normal[0],
            two_sigma(&f.covariance, 0),
            f.normal[1],
            two_sigma(&f.covariance, 1),
            f.normal[2],
            two_sigma(&f.covariance, 2),
            mm(f.offset),
            mm(two_sigma(&f.covariance, 3)),
        );
    }
    for v in &model.object_vertices {
        let _ = writeln!(
            s,
            "  {:<4} vertex p = ({} ±{}, {} ±{}, {} ±{}) mm",
            v.id,
            mm(v.position[0]),
            mm(two_sigma(&v.covariance, 0)),
            mm(v.position[1]),
            mm(two_sigma(&v.covariance, 1)),
            mm(v.position[2]),
            mm(two_sigma(&v.covariance, 2)),
        );
    }
    for e in &model.object_edges {
        let _ = writeln!(
            s,
            "  {:<4} edge   {}–{}  direction ({:.4}, {:.4}, {:.4})",
            e.id, e.vertices[0], e.vertices[1], e.direction[0], e.direction[1], e.direction[2]
        );
    }
    for f in &model.object_faces {
        let _ = writeln!(
            s,
            "  {:<4} object face through {}  n = ({:.4}, {:.4}, {:.4})  d = {} mm",
            f.id,
            f.vertices.join(", "),
            f.normal[0],
            f.normal[1],
            f.normal[2],
            mm(f.offset)
        );
    }
    s
}

/// The summary `run` prints.
pub fn summary(res: &RunOutput, demo: &Path, noise_line: &str) -> String {
    let model = &res.model;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} samples, library `{}`",
        demo.display(),
        model.samples,
        model.library
    );
    if !noise_line.is_empty() {
        let _ = writeln!(s, "{noise_line}");
    }
    if let Some(note) = rate_note(res) {
        let _ = writeln!(s, "{note}");
    }
    let _ = writeln!(s, "contact formations:");
    s.push_str(&segment_table(model));
    let count = |w: &str| model.decisions.iter().filter(|d| d.what == w).count();
    let _ = writeln!(
        s,
        "decisions: {} transition(s), {} false alarm(s), {} switch(es), {} restart(s)",
        count("transition"),
        count("false-alarm"),
        count("switch"),
        count("restart")
    );
    let _ = writeln!(
        s,
        "final features (±2σ; faces in {{w}}, vertices in {{g}}):"
    );
    s.push_str(&feature_table(model));
    s
}

/// What a demonstration faster than the library's reference rate changed in the
/// settings ([`EngineConfig::at_rate`]); `None` at or below that rate.
pub fn rate_note(res: &RunOutput) -> Option<String> {
    let rate = res.rate_hz?;
    let cfg = &res.settings;
    cfg.fold_ratio(rate).map(|_| {
        format!(
            "sampled at {rate:.4} Hz, faster than the {} Hz the library's settings are for: \
             evidence weighed per second as at {} Hz (likelihood power {:.4}), SNIS tail \
             probability {:.3e}",
            cfg.reference_rate_hz, cfg.reference_rate_hz, cfg.likelihood_tempering, cfg.snis_alpha,
        )
    })
}

/// `polyfeat run`.
pub fn run(
    a: &RunArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<ExitCode, super::CliError> {
    match run_inner(a, out, err) {
        Ok(()) => Ok(ExitCode::SUCCESS),
        Err(e) => e.finish(err),
    }
}

fn run_inner(a: &RunArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CommandError> {
    let to_stdout = a.out.as_deref() == Some(Path::new("-"));
    let model_path = a.out.as_deref().filter(|_| !to_stdout);
    // Fail on an unwritable output before doing any work.
    for p in [model_path, a.decomposition.as_deref(), a.trace.as_deref()]
        .into_iter()
        .flatten()
    {
        output::check_writable(p)?;
    }
    let format = match (a.format, a.out.as_deref()) {
        (Some(ModelFormatArg::Json), _) => ModelFormat::Json,
        (Some(ModelFormatArg::Ron), _) => ModelFormat::Ron,
        (None, Some(p)) => ModelFormat::from_path(p),
        (None, None) => ModelFormat::Json,
    };
    let mut lib = load_library(a.library.as_deref())?;
    if !a.without_assumption.is_empty() {
        lib.exclude_assumptions(&a.without_assumption)
            .map_err(|names| {
                let declared: Vec<String> = lib
                    .library
                    .assumptions
                    .iter()
                    .map(|x| x.name.clone())
                    .collect();
                CommandError::UnknownAssumption {
                    library: lib.library.name.clone(),
                    suggestion: crate::diag::did_you_mean(
                        &names[0],
                        declared.iter().map(String::as_str),
                    ),
                    names,
                    declared,
                }
            })?;
    }
    let mut cfg = EngineConfig::from_library(&lib);
    if a.friction_at_rest == FrictionAtRestArg::Disk {
        cfg.friction_at_rest = crate::filter::nmskf::FrictionAtRest::Disk;
        cfg.friction_load_cap = true;
    }
    cfg.decide_after_transient = match a.decide_after_transient {
        TransientDecisionArg::Rest => crate::engine::TransientDecision::AtRest,
        TransientDecisionArg::Never => crate::engine::TransientDecision::Never,
        TransientDecisionArg::Always => crate::engine::TransientDecision::Always,
    };
    let demo = io::read_demonstration(&a.demo, min_samples(&cfg))?;
    show_warnings(err, &demo.warnings).map_err(|e| IoError::Write {
        path: "<stderr>".into(),
        source: e,
    })?;
    let (noise, noise_line) = resolve_sensor_noise(a.sensor_noise, &demo.samples);
    cfg.sensor_noise = noise.model();
    let res = run_engine(&lib, &cfg, &demo.samples, &a.demo)?;
    if let Some(text) = noise_warning(&res.model, &demo.samples, &cfg, &a.demo) {
        writeln!(err, "{text}").map_err(|e| IoError::Write {
            path: "<stderr>".into(),
            source: e,
        })?;
    }
    let mut set = OutputSet::new();
    stage_outputs(
        &mut set,
        &res,
        model_path.map(|p| (p, format)),
        a.decomposition.as_deref(),
        a.trace.as_deref(),
    )?;
    let written: Vec<String> = set.paths().map(|p| p.display().to_string()).collect();
    set.commit()?;
    let text = summary(&res, &a.demo, &noise_line);
    let stdio = |e: std::io::Error| IoError::Write {
        path: "<stdout>".into(),
        source: e,
    };
    if to_stdout {
        write!(out, "{}", output::model_document(&res.model, format)?).map_err(stdio)?;
        write!(err, "{text}").map_err(stdio)?;
    } else {
        write!(out, "{text}").map_err(stdio)?;
        for w in written {
            writeln!(out, "wrote {w}").map_err(stdio)?;
        }
    }
    Ok(())
}
