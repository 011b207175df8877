//! End-to-end: `polyfeat simulate`, `run` and `demo` on simulated files, checked
//! against the simulator (the library API called directly), the input file and the
//! issue's output schema.

mod cli_support;
use cli_support::*;
use polyfeat::io::read_demonstration;
use polyfeat::sim;
use serde::Deserialize;
use std::collections::BTreeMap;

// The output schema of issue 4, with unknown fields rejected except `decisions`.
#[derive(Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct Model {
    library: String,
    samples: usize,
    segments: Vec<Segment>,
    environment_faces: Vec<Face>,
    object_vertices: Vec<Vertex>,
    object_edges: Vec<Edge>,
    object_faces: Vec<ObjectFace>,
    decisions: Vec<Decision>,
}

#[derive(Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct Segment {
    start: usize,
    end: usize,
    kind: Kind,
    formation: String,
    hypothesis: String,
    assumptions: Vec<String>,
    parameters: usize,
    contacts: Vec<Contact>,
    log_evidence: BTreeMap<String, Evidence>,
    #[serde(default)]
    features: Option<Features>,
}

/// A log evidence: a number, or `null` in JSON for a non-finite one.
#[derive(Debug, Deserialize, PartialEq)]
#[serde(untagged)]
enum Evidence {
    Number(f64),
    NonFinite(()),
}

#[derive(Debug, Deserialize, PartialEq, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum Kind {
    Free,
    Contact,
    Transient,
}

#[derive(Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct Contact {
    #[serde(rename = "type")]
    ty: String,
    vertex: String,
    face: String,
}

#[derive(Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct Features {
    environment_faces: Vec<Face>,
    object_vertices: Vec<Vertex>,
}

#[derive(Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct Face {
    id: String,
    normal: [f64; 3],
    offset: f64,
    covariance: Vec<Vec<f64>>,
}

#[derive(Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct Vertex {
    id: String,
    position: [f64; 3],
    covariance: Vec<Vec<f64>>,
}

#[derive(Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct Edge {
    id: String,
    vertices: [String; 2],
    direction: [f64; 3],
}

#[derive(Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct ObjectFace {
    id: String,
    vertices: Vec<String>,
    normal: [f64; 3],
    offset: f64,
}

#[derive(Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct Decision {
    sample: usize,
    what: String,
    detail: String,
}

fn check_cov(c: &[Vec<f64>], n: usize, what: &str) {
    assert_eq!(c.len(), n, "{what}: covariance rows");
    for (i, row) in c.iter().enumerate() {
        assert_eq!(row.len(), n, "{what}: covariance row {i}");
        assert!(row[i] >= 0.0, "{what}: negative variance");
        for (j, &a) in row.iter().enumerate() {
            let b = c[j][i];
            assert!(
                (a - b).abs() <= 1e-9 * (a.abs() + b.abs()) + 1e-300,
                "{what}: covariance not symmetric at ({i},{j})"
            );
        }
    }
}

fn check_faces(faces: &[Face], what: &str) {
    for f in faces {
        let n2: f64 = f.normal.iter().map(|x| x * x).sum();
        assert!((n2 - 1.0).abs() < 1e-6, "{what} {}: normal not unit", f.id);
        check_cov(&f.covariance, 4, &format!("{what} {}", f.id));
    }
}

/// Schema and internal consistency of a model written for a demonstration of `n`
/// samples.
fn check_model(m: &Model, n: usize) {
    assert_eq!(m.library, "polyhedral");
    assert_eq!(m.samples, n);
    assert!(!m.segments.is_empty());
    assert_eq!(m.segments[0].start, 0);
    assert_eq!(m.segments.last().unwrap().end, n - 1);
    for w in m.segments.windows(2) {
        assert_eq!(w[1].start, w[0].end + 1, "segments tile the samples");
    }
    let face_ids: Vec<&str> = m.environment_faces.iter().map(|f| f.id.as_str()).collect();
    let vertex_ids: Vec<&str> = m.object_vertices.iter().map(|v| v.id.as_str()).collect();
    for s in &m.segments {
        assert!(s.start <= s.end);
        if s.kind == Kind::Free {
            assert!(s.contacts.is_empty());
        }
        if s.kind == Kind::Contact {
            assert!(!s.contacts.is_empty(), "a contact segment has contacts");
            let f = s
                .features
                .as_ref()
                .expect("contact segments carry features");
            check_faces(&f.environment_faces, "segment face");
            for v in &f.object_vertices {
                check_cov(&v.covariance, 3, &v.id);
            }
        }
        for c in &s.contacts {
            assert_eq!(c.ty, "v-f");
            assert!(
                face_ids.contains(&c.face.as_str()),
                "face {} in the model",
                c.face
            );
            assert!(
                vertex_ids.contains(&c.vertex.as_str()),
                "vertex {} in the model",
                c.vertex
            );
        }
    }
    check_faces(&m.environment_faces, "face");
    for v in &m.object_vertices {
        check_cov(&v.covariance, 3, &v.id);
    }
    for e in &m.object_edges {
        for v in &e.vertices {
            assert!(vertex_ids.contains(&v.as_str()));
        }
    }
}

fn segment_of(m: &Model, i: usize) -> usize {
    m.segments
        .iter()
        .position(|s| s.start <= i && i <= s.end)
        .expect("every sample has a segment")
}

#[test]
fn simulate_writes_the_simulators_samples_and_truth() {
    let dir = tmp();
    let out = polyfeat(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "contact_loss",
            "--seed",
            "7",
            "--out",
            "d.csv",
            "--truth",
            "t.json",
        ],
    );
    assert_eq!(out.code, 0, "{}", out.stderr);
    let want = sim::simulate(&sim::scenario("contact_loss").unwrap(), 7).unwrap();
    let got = read_demonstration(&dir.path().join("d.csv"), 1).unwrap();
    assert!(got.warnings.is_empty(), "{:?}", got.warnings);
    assert_eq!(got.samples.len(), want.samples.len());
    for (a, b) in got.samples.iter().zip(&want.samples) {
        assert_eq!(a.t, b.t);
        assert_eq!(a.pose.t, b.pose.t);
        assert_eq!(a.wrench, b.wrench);
        assert!((a.pose.r - b.pose.r).abs().max() < 1e-12);
    }
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("t.json")).unwrap()).unwrap();
    assert_eq!(truth["scenario"], "contact_loss");
    assert_eq!(truth["seed"], 7);
    let segs = truth["segments"].as_array().unwrap();
    assert_eq!(segs.len(), want.truth.segments.len());
    for (a, b) in segs.iter().zip(&want.truth.segments) {
        assert_eq!(a["start"], b.start);
        assert_eq!(a["end"], b.end);
        assert_eq!(a["contacts"].as_array().unwrap().len(), b.contacts.len());
    }
    // Same seed, same bytes; another seed, another file.
    let again = polyfeat(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "contact_loss",
            "--seed",
            "7",
            "--out",
            "e.csv",
        ],
    );
    assert_eq!(again.code, 0);
    let other = polyfeat(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "contact_loss",
            "--seed",
            "8",
            "--out",
            "f.csv",
        ],
    );
    assert_eq!(other.code, 0);
    let read = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
    assert_eq!(read("d.csv"), read("e.csv"));
    assert_ne!(read("d.csv"), read("f.csv"));
}

/// `simulate --sensor-noise` writes the scenario with that sensor: the wrench of the
/// free-space samples at the start (no contact, so noise alone) has the given
/// standard deviations, and the trajectory and truth are the scenario's.
#[test]
fn simulate_with_a_sensor_noise_writes_that_noise() {
    let dir = tmp();
    let out = polyfeat(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "cube_in_corner",
            "--seed",
            "3",
            "--sensor-noise",
            "1.5,0.2,1e-3,5e-3",
            "--out",
            "d.csv",
        ],
    );
    assert_eq!(out.code, 0, "{}", out.stderr);
    let got = read_demonstration(&dir.path().join("d.csv"), 1).unwrap();
    let sim0 = sim::simulate(&sim::scenario("cube_in_corner").unwrap(), 3).unwrap();
    let free = sim0.truth.segments[0].end + 1;
    assert!(free >= 150, "a free-space start of {free} samples");
    for (axis, want) in [(0, 1.5), (1, 1.5), (2, 1.5), (3, 0.2), (4, 0.2), (5, 0.2)] {
        let v: Vec<f64> = got.samples[..free].iter().map(|s| s.wrench[axis]).collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        // The sample standard deviation of n normal values: relative error ≈ 1/√(2n).
        assert!(
            (sd / want - 1.0).abs() < 4.0 / (2.0 * n).sqrt(),
            "wrench axis {axis}: sd {sd}, want {want}"
        );
    }
    assert_eq!(got.samples.len(), sim0.samples.len());
}

/// `run` warns when the free-space wrench (the sensor's noise alone) scatters far
/// more than the sensor noise it assumes (`--sensor-noise paper` on a noisier
/// sensor), and names the option; not when told, not on the paper's sensor, and not by
/// default, where it reads the noise off the demonstration and says so.
#[test]
fn run_warns_of_a_sensor_noisier_than_assumed() {
    let dir = tmp();
    let noisy = "1,0.1,1e-3,5e-3";
    for (seed, file, noise) in [(1, "noisy.csv", Some(noisy)), (1, "paper.csv", None)] {
        let mut args = vec!["simulate", "--scenario", "contact_loss", "--out", file];
        let s = seed.to_string();
        args.extend(["--seed", s.as_str()]);
        if let Some(n) = noise {
            args.extend(["--sensor-noise", n]);
        }
        let out = polyfeat(dir.path(), &args);
        assert_eq!(out.code, 0, "{}", out.stderr);
    }
    let auto = polyfeat(dir.path(), &["run", "noisy.csv"]);
    assert_eq!(auto.code, 0, "{}", auto.stderr);
    assert!(!auto.stderr.contains("in free space"), "{}", auto.stderr);
    assert!(
        auto.stdout
            .contains("sensor noise read off the demonstration (fourth differences): force 1.")
            && auto.stdout.contains("used (over 2× the paper's sensor)"),
        "{}",
        auto.stdout
    );
    let untold = polyfeat(dir.path(), &["run", "noisy.csv", "--sensor-noise", "paper"]);
    assert_eq!(untold.code, 0, "{}", untold.stderr);
    assert!(
        untold.stderr.contains("warning: noisy.csv: in free space")
            && untold.stderr.contains("--sensor-noise"),
        "no warning:\n{}",
        untold.stderr
    );
    let told = polyfeat(dir.path(), &["run", "noisy.csv", "--sensor-noise", noisy]);
    assert_eq!(told.code, 0, "{}", told.stderr);
    assert!(!told.stderr.contains("in free space"), "{}", told.stderr);
    let paper = polyfeat(dir.path(), &["run", "paper.csv"]);
    assert_eq!(paper.code, 0, "{}", paper.stderr);
    assert!(!paper.stderr.contains("in free space"), "{}", paper.stderr);
    assert!(
        paper
            .stdout
            .contains("within 2× of the paper's sensor, which is used"),
        "{}",
        paper.stdout
    );
}

/// `simulate --rate` writes the scenario at that rate (the CSV's first comment line
/// says how to make it again, the truth names the rate) and `run` says what it folded
/// back to the library's 10 Hz; at the scenario's own rate it says nothing.
#[test]
fn a_faster_demonstration_is_simulated_and_reported() {
    let dir = tmp();
    for (file, rate) in [("fast.csv", Some("50")), ("own.csv", None)] {
        let mut args = vec!["simulate", "--scenario", "contact_loss", "--out", file];
        let truth = format!("{file}.json");
        args.extend(["--truth", truth.as_str()]);
        if let Some(r) = rate {
            args.extend(["--rate", r]);
        }
        let out = polyfeat(dir.path(), &args);
        assert_eq!(out.code, 0, "{}", out.stderr);
    }
    let text = std::fs::read_to_string(dir.path().join("fast.csv")).unwrap();
    assert!(
        text.lines()
            .next()
            .is_some_and(|l| l.ends_with("--seed 1 --rate 50")),
        "{}",
        text.lines().next().unwrap_or_default()
    );
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("fast.csv.json")).unwrap())
            .unwrap();
    assert_eq!(truth["rate_hz"], 50.0);
    let slow = read_demonstration(&dir.path().join("own.csv"), 1).unwrap();
    let fast = read_demonstration(&dir.path().join("fast.csv"), 1).unwrap();
    let span = |d: &polyfeat::io::Demonstration| d.samples.last().unwrap().t - d.samples[0].t;
    assert!((span(&fast) - span(&slow)).abs() < 0.1, "same duration");
    assert!(fast.samples.len() > 4 * slow.samples.len());
    let out = polyfeat(dir.path(), &["run", "fast.csv"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(
        out.stdout
            .contains("sampled at 50.0000 Hz, faster than the 10 Hz")
            && out.stdout.contains("likelihood power 0.2000")
            && out.stdout.contains("SNIS tail probability 1.000e-3"),
        "{}",
        out.stdout
    );
    let out = polyfeat(dir.path(), &["run", "own.csv"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(!out.stdout.contains("sampled at"), "{}", out.stdout);
}

#[test]
fn simulate_list_names_every_scenario() {
    let out = polyfeat(&repo(), &["simulate", "--list"]);
    assert_eq!(out.code, 0);
    let names: Vec<&str> = out
        .stdout
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert_eq!(names, sim::scenario_names());
    for name in sim::scenario_names() {
        let n = sim::scenario(name).unwrap().total_samples();
        assert!(out.stdout.contains(&format!("{n} samples")));
    }
}

/// Simulate `scenario`, run it with every output, and check the outputs against the
/// input file and each other.
fn run_and_check(scenario: &str, seed: &str) {
    let dir = tmp();
    let p = dir.path();
    let s = polyfeat(
        p,
        &[
            "simulate",
            "--scenario",
            scenario,
            "--seed",
            seed,
            "--out",
            "demo.csv",
        ],
    );
    assert_eq!(s.code, 0, "{}", s.stderr);
    // From a directory without `library/`: the embedded library is used.
    assert!(!p.join("library").exists());
    let out = polyfeat(
        p,
        &[
            "run",
            "demo.csv",
            "--out",
            "model.json",
            "--decomposition",
            "phi.csv",
            "--trace",
            "trace.csv",
        ],
    );
    assert_eq!(out.code, 0, "stderr:\n{}", out.stderr);
    let demo = read_demonstration(&p.join("demo.csv"), 1).unwrap();
    let n = demo.samples.len();
    let m: Model = serde_json::from_str(&std::fs::read_to_string(p.join("model.json")).unwrap())
        .expect("model.json follows the schema");
    check_model(&m, n);

    // The summary covers every segment: a row whose range contains it names its
    // formation, parameter count and hypothesis (a CF's row spans the transients
    // detected inside it, and counts them), and the rows tile the samples in order.
    assert!(out
        .stdout
        .contains(&format!("{n} samples, library `polyhedral`")));
    let rows: Vec<(usize, usize, &str)> = out
        .stdout
        .lines()
        .filter_map(|l| {
            let first = l.split_whitespace().next()?;
            let (a, b) = first.split_once('-')?;
            Some((a.parse().ok()?, b.parse().ok()?, l))
        })
        .collect();
    assert!(rows.len() <= m.segments.len());
    assert_eq!(rows.first().map(|r| r.0), Some(0));
    assert_eq!(rows.last().map(|r| r.1), Some(n - 1));
    for w in rows.windows(2) {
        assert_eq!(w[1].0, w[0].1 + 1, "rows {:?} and {:?}", w[0].2, w[1].2);
    }
    let mut merged = 0;
    for s in &m.segments {
        let &(a, b, line) = rows
            .iter()
            .find(|r| r.0 <= s.start && s.end <= r.1)
            .unwrap_or_else(|| panic!("summary row for {}-{}", s.start, s.end));
        if s.kind == Kind::Transient {
            merged += usize::from((a, b) != (s.start, s.end));
            continue;
        }
        assert!(line.contains(&s.formation));
        assert!(line.contains(&format!(" {} ", s.parameters)));
        if !s.hypothesis.is_empty() {
            assert!(line.contains(&s.hypothesis));
        }
    }
    // The transients counted in the rows are the ones merged into them.
    let counted: usize = rows
        .iter()
        .filter(|r| r.2.contains(" contact "))
        // Columns: samples, kind, formation, params, then the count when there is one.
        .filter_map(|r| r.2.split_whitespace().nth(4)?.parse::<usize>().ok())
        .sum();
    assert_eq!(counted, merged);
    for f in &m.environment_faces {
        assert!(out.stdout.contains(&format!("{} ", f.id)));
    }

    // phi.csv: one row per sample, t as in the input, the segment containing the sample.
    let (h, rows) = read_csv(&p.join("phi.csv"));
    assert_eq!(&h[..2], ["t", "segment"]);
    assert_eq!(&h[h.len() - 2..], ["residual_force", "residual_moment"]);
    let k = (h.len() - 4) / 2;
    for i in 1..=k {
        assert_eq!(h[2 * i], format!("phi{i}"));
        assert_eq!(h[2 * i + 1], format!("phi{i}_std"));
    }
    assert_eq!(rows.len(), n);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), h.len(), "row {i} width");
        assert_eq!(r[0].parse::<f64>().unwrap(), demo.samples[i].t, "row {i} t");
        assert_eq!(
            r[1].parse::<usize>().unwrap(),
            segment_of(&m, i),
            "row {i} segment"
        );
        // During a transient the estimates are frozen and nothing is reconstructed.
        let kind = m.segments[segment_of(&m, i)].kind;
        if r[h.len() - 2].is_empty() {
            assert_eq!(
                kind,
                Kind::Transient,
                "row {i}: residual missing in a {kind:?}"
            );
            assert!(r[h.len() - 1].is_empty());
            continue;
        }
        let res_f: f64 = r[h.len() - 2].parse().unwrap();
        let res_m: f64 = r[h.len() - 1].parse().unwrap();
        assert!(res_f >= 0.0 && res_m >= 0.0);
        // In free space nothing is modelled: the residual is the measured wrench.
        if m.segments[segment_of(&m, i)].kind == Kind::Free
            && r[2..h.len() - 2].iter().all(|c| c.is_empty())
        {
            let w = demo.samples[i].wrench;
            let f = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
            let mo = (w[3] * w[3] + w[4] * w[4] + w[5] * w[5]).sqrt();
            assert!(
                (res_f - f).abs() <= 1e-9 * (1.0 + f),
                "row {i}: {res_f} vs {f}"
            );
            assert!(
                (res_m - mo).abs() <= 1e-9 * (1.0 + mo),
                "row {i}: {res_m} vs {mo}"
            );
        }
    }

    // trace.csv: one row per sample, t as in the input, boundaries positive.
    let (h, rows) = read_csv(&p.join("trace.csv"));
    assert_eq!(
        h,
        [
            "t",
            "nis",
            "snis",
            "snis_boundary",
            "transient",
            "transient_boundary"
        ]
    );
    assert_eq!(rows.len(), n);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0].parse::<f64>().unwrap(), demo.samples[i].t);
        assert!(r[5].parse::<f64>().unwrap() > 0.0);
    }

    // RON carries the same content; a second run gives the same bytes.
    let ron_out = polyfeat(p, &["run", "demo.csv", "--out", "model.ron"]);
    assert_eq!(ron_out.code, 0, "{}", ron_out.stderr);
    let r: Model = ron::from_str(&std::fs::read_to_string(p.join("model.ron")).unwrap())
        .expect("model.ron follows the schema");
    assert_eq!(r.samples, m.samples);
    assert_eq!(r.segments.len(), m.segments.len());
    for (a, b) in r.segments.iter().zip(&m.segments) {
        assert_eq!((a.start, a.end, a.kind), (b.start, b.end, b.kind));
        assert_eq!(a.contacts, b.contacts);
        assert_eq!(a.hypothesis, b.hypothesis);
    }
    for (a, b) in r.environment_faces.iter().zip(&m.environment_faces) {
        assert_eq!(a.id, b.id);
        assert!((a.offset - b.offset).abs() <= 1e-12 * (1.0 + b.offset.abs()));
    }
    let json_again = polyfeat(
        p,
        &["run", "demo.csv", "--format", "json", "--out", "again.json"],
    );
    assert_eq!(json_again.code, 0);
    assert_eq!(
        std::fs::read(p.join("model.json")).unwrap(),
        std::fs::read(p.join("again.json")).unwrap(),
        "the pipeline is deterministic"
    );
    // `--out -`: the model on stdout, the summary on stderr.
    let piped = polyfeat(p, &["run", "demo.csv", "--out", "-"]);
    assert_eq!(piped.code, 0);
    let m2: Model = serde_json::from_str(&piped.stdout).expect("JSON on stdout");
    assert_eq!(m2.segments.len(), m.segments.len());
    assert!(piped.stderr.contains("contact formations:"));
}

#[test]
fn run_on_cube_in_corner() {
    run_and_check("cube_in_corner", "3");
}

#[test]
fn run_on_contact_loss() {
    run_and_check("contact_loss", "5");
}

#[test]
fn explicit_library_equals_embedded_default() {
    let dir = tmp();
    let p = dir.path();
    let s = polyfeat(
        p,
        &[
            "simulate",
            "--scenario",
            "contact_loss",
            "--seed",
            "2",
            "--out",
            "d.csv",
        ],
    );
    assert_eq!(s.code, 0);
    let lib = repo().join("library/polyhedral.ron");
    let a = polyfeat(
        p,
        &[
            "run",
            "d.csv",
            "--library",
            lib.to_str().unwrap(),
            "--out",
            "a.json",
        ],
    );
    let b = polyfeat(p, &["run", "d.csv", "--out", "b.json"]);
    assert_eq!((a.code, b.code), (0, 0), "{}{}", a.stderr, b.stderr);
    let read = |f: &str| std::fs::read(p.join(f)).unwrap();
    assert_eq!(read("a.json"), read("b.json"));
}

/// The table row for `param` in the demo's output: its whitespace-separated cells.
fn table_row<'a>(stdout: &'a str, param: &str) -> Vec<&'a str> {
    stdout
        .lines()
        .find(|l| l.split_whitespace().next() == Some(param))
        .unwrap_or_else(|| panic!("row {param} in:\n{stdout}"))
        .split_whitespace()
        .collect()
}

#[test]
fn demo_prints_fig5_and_writes_its_files() {
    let dir = tmp();
    let out = polyfeat(dir.path(), &["demo", "--out-dir", "d"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let d = dir.path().join("d");
    assert_eq!(
        listing(&d),
        [
            "demo.csv",
            "model.json",
            "phi.csv",
            "trace.csv",
            "truth.json"
        ]
    );
    // The truth the demo used is the simulator's cube_in_corner, seed 1.
    let sim = sim::simulate(&sim::scenario("cube_in_corner").unwrap(), 1).unwrap();
    let m: Model =
        serde_json::from_str(&std::fs::read_to_string(d.join("model.json")).unwrap()).unwrap();
    check_model(&m, sim.samples.len());
    let f1 = sim.truth.face("f1").unwrap();
    let f2 = sim.truth.face("f2").unwrap();
    let v1 = sim.truth.vertex("v1").unwrap();
    let v4 = sim.truth.vertex("v4").unwrap();
    let want = [
        ("a1", f1.normal[0], 1.0, "0.00000"),
        ("b1", f1.normal[1], 1.0, "0.00000"),
        ("c1", f1.normal[2], 1.0, "1.00000"),
        ("d1", f1.offset, 1000.0, "680.00"),
        ("px1", v1.position[0], 1000.0, "125.00"),
        ("py1", v1.position[1], 1000.0, "125.00"),
        ("pz1", v1.position[2], 1000.0, "315.00"),
        ("a2", f2.normal[0], 1.0, "-1.00000"),
        ("b2", f2.normal[1], 1.0, "0.00000"),
        ("c2", f2.normal[2], 1.0, "0.00000"),
        ("d2", f2.offset, 1000.0, "-1000.00"),
        ("px2", v4.position[0], 1000.0, "-125.00"),
    ];
    for (param, truth, scale, paper) in want {
        let row = table_row(&out.stdout, param);
        let t: f64 = row[2].parse().unwrap();
        let tol = if scale > 1.0 { 0.006 } else { 0.000006 };
        assert!(
            (t - truth * scale).abs() < tol,
            "{param}: table {t}, truth {}",
            truth * scale
        );
        assert_eq!(row[6], "|");
        assert_eq!(row[7], paper, "{param}: the paper's real value");
        // Estimated rows show the model's final value of the matched feature.
        if row[1].ends_with("=?") {
            assert_eq!(row[3], "-");
            continue;
        }
        let est_id = row[1].split('=').next_back().unwrap();
        let est: f64 = row[3].parse().unwrap();
        let comp = match &param[..param.len() - 1] {
            "a" | "px" => 0,
            "b" | "py" => 1,
            "c" | "pz" => 2,
            _ => 3,
        };
        let value = if param.starts_with('p') {
            m.object_vertices
                .iter()
                .find(|v| v.id == est_id)
                .unwrap()
                .position[comp]
        } else {
            let f = m.environment_faces.iter().find(|f| f.id == est_id).unwrap();
            if comp == 3 {
                f.offset
            } else {
                f.normal[comp]
            }
        };
        assert!(
            (est - value * scale).abs() < tol,
            "{param}: table {est}, model {}",
            value * scale
        );
    }
    for name in ["vertex_face", "Transitions:", "Fig. 5"] {
        assert!(out.stdout.contains(name), "demo output lacks {name}");
    }
}
