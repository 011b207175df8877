//! Demonstration CSV: round trip, column matching, comments, every error with its line
//! and column, quaternion renormalisation, and atomic writes that leave nothing behind.

use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3, Vector6};
use polyfeat::geometry::{Pose, Sample};
use polyfeat::io::{
    atomic_write, parse_demonstration, read_demonstration, write_demonstration, IoError, IoWarning,
    DEMO_COLUMNS,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const HEADER: &str = "t,x,y,z,qw,qx,qy,qz,fx,fy,fz,tx,ty,tz";

fn row(t: f64) -> String {
    // A valid row: unit quaternion (0.6, 0, 0.8, 0) is exact in binary to rounding.
    format!("{t},0.1,0.2,0.3,0.6,0,0.8,0,1,2,3,0.1,0.2,0.3")
}

fn file(rows: &[String]) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    for r in rows {
        s.push_str(r);
        s.push('\n');
    }
    s
}

fn parse(text: &str) -> Result<polyfeat::io::Demonstration, IoError> {
    parse_demonstration(text, Path::new("demo.csv"), 1)
}

fn random_samples(seed: u64, n: usize) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut t = rng.random_range(-5.0..5.0);
    (0..n)
        .map(|k| {
            t += rng.random_range(1e-6..0.3);
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                rng.sample::<f64, _>(StandardNormal),
                rng.sample::<f64, _>(StandardNormal),
                rng.sample::<f64, _>(StandardNormal),
                rng.sample::<f64, _>(StandardNormal),
            ));
            // Mix in awkward magnitudes: tiny, huge, negative zero, integers.
            let odd = match k % 5 {
                0 => 1.234_567_890_123_456_7e-12,
                1 => -9.876_543_210_987_654e17,
                2 => -0.0,
                3 => 42.0,
                _ => rng.random_range(-1.0..1.0) / 3.0,
            };
            Sample {
                t,
                pose: Pose::from_quaternion(
                    &q,
                    Vector3::new(rng.random_range(-2.0..2.0), odd, rng.random::<f64>()),
                ),
                wrench: Vector6::new(
                    rng.sample::<f64, _>(StandardNormal) * 30.0,
                    odd,
                    rng.random::<f64>() * 1e-7,
                    rng.sample::<f64, _>(StandardNormal),
                    -rng.random::<f64>(),
                    rng.random::<f64>() * 1e5,
                ),
            }
        })
        .collect()
}

fn dir_entries(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

#[test]
fn write_then_read_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.csv");
    let samples = random_samples(1, 200);
    let comments = vec!["polyfeat test".to_string(), "two\nlines".to_string()];
    write_demonstration(&path, &samples, &comments).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("# polyfeat test\n# two\n# lines\nt,x,y,z,"));

    let back = read_demonstration(&path, 200).unwrap();
    assert!(back.warnings.is_empty(), "{:?}", back.warnings);
    assert_eq!(back.samples.len(), samples.len());
    for (a, b) in samples.iter().zip(&back.samples) {
        // Bit-exact for every number written as is.
        assert_eq!(a.t.to_bits(), b.t.to_bits());
        for i in 0..3 {
            assert_eq!(a.pose.t[i].to_bits(), b.pose.t[i].to_bits());
        }
        for i in 0..6 {
            assert_eq!(a.wrench[i].to_bits(), b.wrench[i].to_bits());
        }
        // The rotation goes R → quaternion → R: a few ulps.
        assert!((a.pose.r - b.pose.r).abs().max() < 1e-15);
        let (qa, qb) = (a.pose.wxyz(), b.pose.wxyz());
        for i in 0..4 {
            assert!((qa[i] - qb[i]).abs() < 1e-15);
        }
    }
    // No temporary file is left next to the output.
    assert_eq!(dir_entries(dir.path()), vec![path.clone()]);
}

#[test]
fn columns_in_any_order_with_extra_columns() {
    // Values chosen by hand; the header is permuted and carries two unknown columns.
    let text = "\
note,tz,ty,tx,fz,fy,fx,qz,qy,qx,qw,z,y,x,t,k
a,6,5,4,3,2,1,0,0.8,0,0.6,0.3,0.2,0.1,0.5,7
b,-6,-5,-4,-3,-2,-1,0.6,0,0,0.8,-0.3,-0.2,-0.1,1.5,8
";
    let d = parse(text).unwrap();
    assert_eq!(d.samples.len(), 2);
    let s = &d.samples[0];
    assert_eq!(s.t, 0.5);
    assert_eq!(s.pose.t, Vector3::new(0.1, 0.2, 0.3));
    assert_eq!(s.wrench, Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0));
    // q = (0.6, 0, 0.8, 0): rotation about y by 2·atan2(0.8, 0.6).
    let expected = Pose::from_wxyz(0.6, 0.0, 0.8, 0.0, Vector3::zeros()).r;
    assert!((s.pose.r - expected).abs().max() < 1e-15);
    let s = &d.samples[1];
    assert_eq!(s.t, 1.5);
    assert_eq!(s.wrench, Vector6::new(-1.0, -2.0, -3.0, -4.0, -5.0, -6.0));
    let expected = Pose::from_wxyz(0.8, 0.0, 0.0, 0.6, Vector3::zeros()).r;
    assert!((s.pose.r - expected).abs().max() < 1e-15);
    assert_eq!(
        d.warnings,
        vec![IoWarning::IgnoredColumns {
            path: PathBuf::from("demo.csv"),
            line: 1,
            columns: vec!["note".into(), "k".into()],
        }]
    );
}

#[test]
fn comments_blank_lines_whitespace_and_crlf() {
    let text = "\u{feff}# recorded 2024\r\n\r\n   # indented comment\r\n t , x,y,z,qw,qx,qy,qz,fx,fy,fz,tx,ty,tz \r\n# between\r\n  0.0 ,\t1, 2 ,3,1,0,0,0,0,0,0,0,0,0\r\n\r\n1.0,1,2,3,1,0,0,0,0,0,-9.81,0,0,0\r\n";
    let d = parse(text).unwrap();
    assert!(d.warnings.is_empty());
    assert_eq!(d.samples.len(), 2);
    assert_eq!(d.samples[0].pose.t, Vector3::new(1.0, 2.0, 3.0));
    assert_eq!(d.samples[1].wrench[2], -9.81);
    assert_eq!(d.samples[0].pose.r, nalgebra::Matrix3::identity());
}

/// The rendered message names the file, the line and the column.
fn assert_names(e: &IoError, line: usize, column: &str) {
    let msg = e.to_string();
    assert!(msg.contains("demo.csv"), "{msg}");
    assert!(msg.contains(&format!(":{line}:")), "{msg}");
    assert!(msg.contains(&format!("`{column}`")), "{msg}");
}

#[test]
fn missing_column_suggests_a_near_name() {
    let text = "# c\nt,x,y,z,q_w,qx,qy,qz,fx,fy,fz,tx,ty,tz\n".to_string() + &row(0.0) + "\n";
    let e = parse(&text).unwrap_err();
    match &e {
        IoError::MissingColumn {
            line,
            column,
            suggestion,
            ..
        } => {
            assert_eq!((*line, column.as_str()), (2, "qw"));
            assert_eq!(suggestion.as_deref(), Some("q_w"));
        }
        other => panic!("wrong error {other:?}"),
    }
    assert_names(&e, 2, "qw");
    assert!(e.to_string().contains("did you mean `qw`"), "{e}");

    // Case only.
    let text = HEADER.replace("fz", "FZ") + "\n" + &row(0.0);
    match parse(&text).unwrap_err() {
        IoError::MissingColumn {
            column, suggestion, ..
        } => assert_eq!((column.as_str(), suggestion.as_deref()), ("fz", Some("FZ"))),
        other => panic!("wrong error {other:?}"),
    }
    // Nothing near: no suggestion, the message lists the expected header.
    let text = HEADER.replace(",tz", ",torque_z_in_nm") + "\n" + &row(0.0);
    let e = parse(&text).unwrap_err();
    match &e {
        IoError::MissingColumn {
            column, suggestion, ..
        } => assert_eq!((column.as_str(), suggestion.as_deref()), ("tz", None)),
        other => panic!("wrong error {other:?}"),
    }
    assert!(e.to_string().contains(HEADER), "{e}");
}

#[test]
fn duplicated_column() {
    let text = format!("{HEADER},x\n{},9\n", row(0.0));
    let e = parse(&text).unwrap_err();
    match &e {
        IoError::DuplicateColumn {
            line,
            column,
            first,
            second,
            ..
        } => assert_eq!((*line, column.as_str(), *first, *second), (1, "x", 2, 15)),
        other => panic!("wrong error {other:?}"),
    }
    assert_names(&e, 1, "x");
}

#[test]
fn cell_not_a_number_and_non_finite() {
    for (bad, nonfinite) in [
        ("abc", false),
        ("", false),
        ("1.2.3", false),
        ("0x10", false),
        ("NaN", true),
        ("nan", true),
        ("inf", true),
        ("-infinity", true),
        ("1e400", true),
    ] {
        // Line 5 (after a comment, the header and two good rows), column fy.
        let bad_row = row(2.0).replacen(",2,3,0.1", &format!(",{bad},3,0.1"), 1);
        let text = format!("# c\n{}", file(&[row(0.0), row(1.0), bad_row]));
        let e = parse(&text).unwrap_err();
        match (&e, nonfinite) {
            (
                IoError::NotANumber {
                    line, column, text, ..
                },
                false,
            )
            | (
                IoError::NonFinite {
                    line, column, text, ..
                },
                true,
            ) => {
                assert_eq!((*line, column.as_str(), text.as_str()), (5, "fy", bad));
            }
            other => panic!("`{bad}`: wrong error {other:?}"),
        }
        assert_names(&e, 5, "fy");
    }
}

#[test]
fn short_and_long_rows() {
    let short = "0,0.1,0.2,0.3,1,0,0,0,1,2,3,0.1".to_string();
    let e = parse(&file(&[row(0.0), short])).unwrap_err();
    match &e {
        IoError::MissingCell {
            line,
            column,
            found,
            expected,
            ..
        } => assert_eq!(
            (*line, column.as_str(), *found, *expected),
            (3, "ty", 12, 14)
        ),
        other => panic!("wrong error {other:?}"),
    }
    assert_names(&e, 3, "ty");
    let long = row(1.0) + ",";
    match parse(&file(&[row(0.0), long])).unwrap_err() {
        IoError::ExtraCells {
            line,
            found,
            expected,
            ..
        } => assert_eq!((line, found, expected), (3, 15, 14)),
        other => panic!("wrong error {other:?}"),
    }
}

#[test]
fn empty_header_only_and_too_few() {
    for text in ["", "\n\n", "# only\n# comments\n", "   \n"] {
        let e = parse(text).unwrap_err();
        assert!(matches!(e, IoError::Empty { .. }), "{text:?}: {e:?}");
        assert!(e.to_string().contains("demo.csv"));
    }
    let e = parse(&format!("# c\n{HEADER}\n# no data\n")).unwrap_err();
    assert!(matches!(e, IoError::HeaderOnly { line: 2, .. }), "{e:?}");
    assert!(e.to_string().contains("demo.csv:2:"));

    let text = file(&[row(0.0), row(1.0), row(2.0)]);
    let e = parse_demonstration(&text, Path::new("demo.csv"), 5).unwrap_err();
    assert!(
        matches!(
            e,
            IoError::TooFewSamples {
                found: 3,
                min: 5,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains('3') && e.to_string().contains('5'));
    assert_eq!(
        parse_demonstration(&text, Path::new("demo.csv"), 3)
            .unwrap()
            .samples
            .len(),
        3
    );
}

#[test]
fn time_must_strictly_increase() {
    for t2 in [1.0, 0.5] {
        let text = format!("# c\n{}", file(&[row(0.0), row(1.0), row(t2)]));
        let e = parse(&text).unwrap_err();
        match &e {
            IoError::TimeNotIncreasing {
                line,
                previous_line,
                t,
                previous_t,
                ..
            } => assert_eq!((*line, *previous_line, *t, *previous_t), (5, 4, t2, 1.0)),
            other => panic!("wrong error {other:?}"),
        }
        assert_names(&e, 5, "t");
        assert!(e.to_string().contains("line 4"), "{e}");
    }
}

#[test]
fn quaternion_renormalised_within_tolerance_error_beyond() {
    // Scale a unit quaternion by (1 + ε).
    let q = |t: f64, s: f64| {
        format!(
            "{t},0,0,0,{},{},{},{},0,0,0,0,0,0",
            0.5 * s,
            0.5 * s,
            -0.5 * s,
            0.5 * s
        )
    };
    let unit = Pose::from_wxyz(0.5, 0.5, -0.5, 0.5, Vector3::zeros()).r;
    // Rounding-level deviation: silent.
    let d = parse(&file(&[q(0.0, 1.0 + 1e-12), q(1.0, 1.0)])).unwrap();
    assert!(d.warnings.is_empty());
    // Within 1e-3: renormalised, one warning naming the rows.
    let d = parse(&file(&[
        q(0.0, 1.0),
        q(1.0, 1.0 + 2e-4),
        q(2.0, 1.0 - 9e-4),
        q(3.0, 1.0 + 5e-4),
    ]))
    .unwrap();
    match d.warnings.as_slice() {
        [IoWarning::QuaternionRenormalised {
            rows,
            first_line,
            worst_line,
            worst_deviation,
            ..
        }] => {
            assert_eq!((*rows, *first_line, *worst_line), (3, 3, 4));
            assert!((worst_deviation - 9e-4).abs() < 1e-12);
        }
        other => panic!("wrong warnings {other:?}"),
    }
    let w = d.warnings[0].to_string();
    assert!(
        w.contains("demo.csv:3:") && w.contains("qw") && w.contains("line 4"),
        "{w}"
    );
    for s in &d.samples {
        assert!((s.pose.r - unit).abs().max() < 1e-15);
        assert!(
            (s.pose.r.transpose() * s.pose.r - nalgebra::Matrix3::identity())
                .abs()
                .max()
                < 1e-15
        );
    }
    // Beyond 1e-3: an error on that line.
    for s in [1.0 + 1.5e-3, 1.0 - 2e-3, 0.0, 2.0] {
        let e = parse(&file(&[q(0.0, 1.0), q(1.0, s)])).unwrap_err();
        match &e {
            IoError::QuaternionNotUnit { line, norm, .. } => {
                assert_eq!(*line, 3);
                assert!((norm - s).abs() < 1e-12);
            }
            other => panic!("wrong error {other:?}"),
        }
        assert_names(&e, 3, "qw,qx,qy,qz");
    }
}

#[test]
fn unreadable_and_non_utf8_files_name_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.csv");
    let e = read_demonstration(&missing, 1).unwrap_err();
    assert!(matches!(e, IoError::Read { .. }));
    assert!(e.to_string().contains(&missing.display().to_string()));

    let bad = dir.path().join("bad.csv");
    let mut bytes = file(&[row(0.0)]).into_bytes();
    bytes.extend_from_slice(b"1,\xff\xfe,0\n");
    std::fs::write(&bad, bytes).unwrap();
    let e = read_demonstration(&bad, 1).unwrap_err();
    assert!(matches!(e, IoError::NotUtf8 { line: 3, .. }), "{e:?}");
    assert!(e.to_string().contains("bad.csv:3:"));
    // A directory is not readable as a file.
    assert!(matches!(
        read_demonstration(dir.path(), 1),
        Err(IoError::Read { .. })
    ));
}

#[test]
fn failed_writes_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let samples = random_samples(2, 10);

    // Missing target directory.
    let path = dir.path().join("no_such_dir").join("out.csv");
    let e = write_demonstration(&path, &samples, &[]).unwrap_err();
    assert!(matches!(e, IoError::Write { .. }));
    assert!(e.to_string().contains(&path.display().to_string()), "{e}");
    assert!(e.to_string().contains("does not exist"), "{e}");
    let msg = e
        .to_string()
        .replace(&dir.path().display().to_string(), "DIR");
    assert!(!msg.contains(".tmp"), "no temporary path in {msg}");
    assert!(!path.exists());
    assert!(dir_entries(dir.path()).is_empty());

    // The target is an existing directory.
    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    let e = write_demonstration(&sub, &samples, &[]).unwrap_err();
    assert!(matches!(e, IoError::Write { .. }), "{e:?}");
    assert!(e.to_string().contains(&sub.display().to_string()));
    assert_eq!(dir_entries(dir.path()), vec![sub.clone()]);
    assert!(dir_entries(&sub).is_empty());

    // The parent is a regular file.
    let f = dir.path().join("plain");
    std::fs::write(&f, b"keep").unwrap();
    let e = atomic_write(&f.join("out.csv"), b"x").unwrap_err();
    assert!(matches!(e, IoError::Write { .. }));
    assert!(e.to_string().contains("is not a directory"), "{e}");
    assert_eq!(dir_entries(dir.path()), vec![f.clone(), sub.clone()]);

    // A sample with a NaN: refused, and an existing output is untouched.
    let out = dir.path().join("out.csv");
    write_demonstration(&out, &samples, &[]).unwrap();
    let before = std::fs::read(&out).unwrap();
    let mut broken = samples.clone();
    broken[7].wrench[4] = f64::NAN;
    match write_demonstration(&out, &broken, &[]).unwrap_err() {
        IoError::NonFiniteSample { index, field, .. } => assert_eq!((index, field), (7, "ty")),
        other => panic!("wrong error {other:?}"),
    }
    assert_eq!(std::fs::read(&out).unwrap(), before);
    assert_eq!(
        dir_entries(dir.path()),
        vec![out.clone(), f.clone(), sub.clone()]
    );
}

#[test]
fn atomic_write_replaces_and_sets_ordinary_permissions() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.json");
    atomic_write(&path, b"first").unwrap();
    atomic_write(&path, b"second").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"second");
    assert_eq!(dir_entries(dir.path()), vec![path.clone()]);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o644);
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o640)).unwrap();
        atomic_write(&path, b"third").unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640, "replacing keeps the old permissions");
    }
    assert_eq!(DEMO_COLUMNS.join(","), HEADER);
}
