//! The data set: the authors' grid (size, order, CSV form), reading it back, the standardiser,
//! the split, and the `tflite-rs dataset` command.

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};

use tflite_rs::dataset::{
    arange, generate, read_csv, read_csv_from, split, try_split, write_csv, Arange, DatasetError,
    GridSpec, SizeRange, Standardiser, StandardiserError, COLUMNS, FEATURES, HEADER, TARGETS,
};
use tflite_rs::kinematics::{Position, Robot, PAPER_DRUM_RADIUS};

const BIN: &str = env!("CARGO_BIN_EXE_tflite-rs");

fn csv_text(samples: &[tflite_rs::dataset::Sample]) -> String {
    let mut out = Vec::new();
    write_csv(samples, &mut out).unwrap();
    String::from_utf8(out).unwrap()
}

#[test]
fn authors_grid_has_110592_rows_in_the_authors_order() {
    let spec = GridSpec::default();
    assert_eq!(
        spec.sizes,
        vec![1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5]
    );
    assert_eq!(spec.radii, vec![PAPER_DRUM_RADIUS]);
    assert_eq!(spec.step, 1.0);
    assert_eq!(spec.row_count().unwrap(), 110_592);
    let rows = generate(&spec).unwrap();
    assert_eq!(rows.len(), 110_592);

    // The same loops written out plainly: B, D, H, r, then x, y, z.
    let mut expected = Vec::new();
    for &b in &spec.sizes {
        for &d in &spec.sizes {
            for &h in &spec.sizes {
                let (mut x, mut count_x) = (0.0, 0);
                while x < b {
                    let mut y = 0.0;
                    while y < d {
                        let mut z = 0.0;
                        while z < h {
                            expected.push((b, d, h, x, y, z));
                            z += 1.0;
                        }
                        y += 1.0;
                    }
                    x += 1.0;
                    count_x += 1;
                }
                assert_eq!(count_x, b.ceil() as usize);
            }
        }
    }
    assert_eq!(expected.len(), rows.len());
    for (i, (s, &(b, d, h, x, y, z))) in rows.iter().zip(&expected).enumerate() {
        assert_eq!(
            (
                s.frame.breadth,
                s.frame.depth,
                s.frame.height,
                s.position.x,
                s.position.y,
                s.position.z
            ),
            (b, d, h, x, y, z),
            "row {i}"
        );
        assert_eq!(s.drum_radius, PAPER_DRUM_RADIUS);
        let robot = Robot::point(s.frame, s.drum_radius).unwrap();
        assert_eq!(s.rotations, robot.inverse(s.position).unwrap(), "row {i}");
        assert_eq!(s.features(), [x, y, z, b, d, h]);
        assert_eq!(s.targets(), s.rotations.0);
    }
}

#[test]
fn radius_loop_sits_inside_the_frame_loops() {
    let spec = GridSpec {
        sizes: vec![1.0, 2.0],
        radii: vec![0.008, 0.009, 0.010],
        step: 1.0,
    };
    let rows = generate(&spec).unwrap();
    // per frame: ceil(B)·ceil(D)·ceil(H) targets, for each radius
    assert_eq!(rows.len(), 3 * (1 + 2) * (1 + 2) * (1 + 2));
    assert_eq!(spec.row_count().unwrap() as usize, rows.len());
    let keys: Vec<(f64, f64, f64, f64)> = rows
        .iter()
        .map(|s| {
            (
                s.frame.breadth,
                s.frame.depth,
                s.frame.height,
                s.drum_radius,
            )
        })
        .collect();
    // first frame (1,1,1) has one target per radius, then (1,1,2) has two per radius
    assert_eq!(
        &keys[..9],
        &[
            (1.0, 1.0, 1.0, 0.008),
            (1.0, 1.0, 1.0, 0.009),
            (1.0, 1.0, 1.0, 0.010),
            (1.0, 1.0, 2.0, 0.008),
            (1.0, 1.0, 2.0, 0.008),
            (1.0, 1.0, 2.0, 0.009),
            (1.0, 1.0, 2.0, 0.009),
            (1.0, 1.0, 2.0, 0.010),
            (1.0, 1.0, 2.0, 0.010),
        ]
    );
    // a larger radius needs proportionally less rotation
    let r8 = rows[3].rotations.0;
    let r10 = rows[7].rotations.0;
    assert_eq!(rows[3].position, rows[7].position);
    for i in 0..4 {
        assert!((r8[i] * 0.008 - r10[i] * 0.010).abs() < 1e-12);
    }
}

#[test]
fn custom_steps_and_sizes_follow_numpy_arange() {
    let spec = GridSpec {
        sizes: "1:2.1:0.5".parse::<SizeRange>().unwrap().values(),
        radii: vec![0.01],
        step: 0.3,
    };
    assert_eq!(spec.sizes, vec![1.0, 1.5, 2.0]);
    let rows = generate(&spec).unwrap();
    // arange(0, 1, 0.3) has 4 values, arange(0, 1.5, 0.3) 5, arange(0, 2, 0.3) 7: 16 per axis
    assert_eq!(rows.len(), 16 * 16 * 16);
    let xs: Vec<f64> = rows
        .iter()
        .filter(|s| s.frame.breadth == 2.0 && s.frame.depth == 1.0 && s.frame.height == 1.0)
        .filter(|s| s.position.y == 0.0 && s.position.z == 0.0)
        .map(|s| s.position.x)
        .collect();
    // numpy 2.4: np.arange(0, 2, 0.3).tolist()
    assert_eq!(
        xs,
        vec![
            0.0,
            0.3,
            0.6,
            0.8999999999999999,
            1.2,
            1.5,
            1.7999999999999998
        ]
    );
}

#[test]
fn csv_header_first_and_last_rows_and_summary() {
    let rows = generate(&GridSpec::default()).unwrap();
    let text = csv_text(&rows);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 110_593);
    assert_eq!(lines[0], "x,y,z,b,d,h,r,theta0,theta1,theta2,theta3");
    assert_eq!(lines[0], HEADER);
    assert_eq!(HEADER.split(',').collect::<Vec<_>>(), COLUMNS);
    assert_eq!(&COLUMNS[..6], FEATURES);
    assert_eq!(&COLUMNS[7..], TARGETS);
    assert!(text.ends_with('\n'));
    let mut ends = lines[..4].to_vec();
    ends.push("...");
    ends.extend_from_slice(&lines[lines.len() - 3..]);
    insta::assert_snapshot!("authors_grid_first_and_last_rows", ends.join("\n"));

    let mut summary = format!("rows: {}\n", rows.len());
    for (c, name) in COLUMNS.iter().enumerate() {
        let values: Vec<f64> = rows.iter().map(|s| s.fields()[c]).collect();
        let min = values.iter().copied().fold(f64::INFINITY, f64::min);
        let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        summary += &format!("{name:>7}: min {min:<20} max {max:<20} mean {mean:.9}\n");
    }
    insta::assert_snapshot!("authors_grid_summary", summary);
}

#[test]
fn csv_round_trips_bit_for_bit() {
    let spec = GridSpec {
        sizes: vec![0.7, 1.3, std::f64::consts::PI],
        radii: vec![0.008, 1.0 / 3.0],
        step: 0.37,
    };
    let rows = generate(&spec).unwrap();
    let text = csv_text(&rows);
    let back = read_csv_from(text.as_bytes(), Path::new("mem.csv")).unwrap();
    assert_eq!(back.len(), rows.len());
    for (a, b) in rows.iter().zip(&back) {
        for (x, y) in a.fields().iter().zip(b.fields()) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
    }
    // and through a file, with CRLF line ends and no final newline
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crlf.csv");
    std::fs::write(&path, text.trim_end().replace('\n', "\r\n")).unwrap();
    assert_eq!(read_csv(&path).unwrap(), rows);
}

fn csv_error(content: &[u8]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("data.csv");
    std::fs::write(&path, content).unwrap();
    let e = read_csv(&path).unwrap_err();
    let text = e.to_string();
    let prefix = format!("{}:", path.display());
    assert!(text.starts_with(&prefix), "{text}");
    text[prefix.len()..].to_string()
}

#[test]
fn read_csv_errors_name_file_line_and_column() {
    let good = "0,0,0,1,1,1,0.008,1,2,3,4\n";
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (b"".to_vec(), "1: the file is empty; expected the header 'x,y,z,b,d,h,r,theta0,theta1,theta2,theta3'"),
        (b"x,y,z\n".to_vec(), "1: expected the header 'x,y,z,b,d,h,r,theta0,theta1,theta2,theta3', found 'x,y,z'"),
        (format!("{HEADER}\n{good}0,0,0,1,1,1,0.008,1,2,3\n").into_bytes(), "3: expected 11 fields, found 10"),
        (format!("{HEADER}\n{good}{good}0,0,0,1,1,1,0.008,1,2,3,4,5\n").into_bytes(), "4: expected 11 fields, found 12"),
        (format!("{HEADER}\n0,0,zero,1,1,1,0.008,1,2,3,4\n").into_bytes(), "2: column 3 (z): 'zero' is not a finite number"),
        (format!("{HEADER}\n0,0,0,1,1,1,0.008,1,NaN,3,4\n").into_bytes(), "2: column 9 (theta1): 'NaN' is not a finite number"),
        (format!("{HEADER}\n0,0,0,1,1,1,0.008,1,2,3,inf\n").into_bytes(), "2: column 11 (theta3): 'inf' is not a finite number"),
        (format!("{HEADER}\n0,0,0,1,1,1,0.008,1,2,3, 4\n").into_bytes(), "2: column 11 (theta3): ' 4' is not a finite number"),
        (format!("{HEADER}\n0,0,0,1,0,1,0.008,1,2,3,4\n").into_bytes(), "2: column 5 (d): must be positive (a length in metres), got 0"),
        (format!("{HEADER}\n0,0,0,1,1,1,-0.008,1,2,3,4\n").into_bytes(), "2: column 7 (r): must be positive (a length in metres), got -0.008"),
        (format!("{HEADER}\n{good}\n{good}").into_bytes(), "3: blank line"),
        ([format!("{HEADER}\n{good}0,0,0,1,1,1,0.008,1,2,3,").as_bytes(), b"\xff\n"].concat(), "3: is not valid UTF-8 text"),
        (format!("{HEADER}\n0,0,0,1,1,1,0.008,1,2,3,{}\n", "9".repeat(60) + "x").into_bytes(), "2: column 11 (theta3): '9999999999999999999999999999999999999999...' is not a finite number"),
    ];
    for (content, want) in cases {
        assert_eq!(csv_error(&content), want);
    }
    // a byte-order mark before the header is tolerated
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bom.csv");
    std::fs::write(&path, format!("\u{feff}{HEADER}\n{good}")).unwrap();
    assert_eq!(read_csv(&path).unwrap().len(), 1);
    // a header with no rows is an empty data set, not an error
    std::fs::write(&path, format!("{HEADER}\n")).unwrap();
    assert!(read_csv(&path).unwrap().is_empty());
    // a missing file names the file
    let missing = dir.path().join("missing.csv");
    let e = read_csv(&missing).unwrap_err();
    assert!(matches!(e, DatasetError::Io { .. }));
    assert!(e
        .to_string()
        .starts_with(&format!("{}: ", missing.display())));
}

#[test]
fn bad_grid_specs_are_errors() {
    let base = GridSpec::default;
    let cases = [
        (
            GridSpec {
                step: 0.0,
                ..base()
            },
            "grid step: must be a positive, finite length in metres, got 0",
        ),
        (
            GridSpec {
                step: f64::NAN,
                ..base()
            },
            "grid step: must be a positive, finite length in metres, got NaN",
        ),
        (
            GridSpec {
                sizes: vec![],
                ..base()
            },
            "grid sizes: needs at least one frame size",
        ),
        (
            GridSpec {
                sizes: vec![1.0, -2.0],
                ..base()
            },
            "grid sizes: frame size #2 must be a positive, finite length in metres, got -2",
        ),
        (
            GridSpec {
                radii: vec![],
                ..base()
            },
            "grid radii: needs at least one drum radius",
        ),
        (
            GridSpec {
                radii: vec![f64::INFINITY],
                ..base()
            },
            "grid radii: drum radius #1 must be a positive, finite length in metres, got inf",
        ),
    ];
    for (spec, want) in cases {
        assert_eq!(spec.validate().unwrap_err().to_string(), want);
        assert_eq!(generate(&spec).unwrap_err().to_string(), want);
        assert!(spec.row_count().is_err());
    }
    // a grid too large for memory is an error, not an abort
    let huge = GridSpec {
        step: 1e-6,
        ..base()
    };
    assert!(huge.row_count().unwrap() > 1u128 << 64);
    let e = generate(&huge).unwrap_err();
    assert!(matches!(e, DatasetError::TooLarge { .. }), "{e}");
    // ...but it can still be streamed lazily, without allocating it
    let mut lazy = huge.samples().unwrap();
    let first = lazy.next().unwrap().unwrap();
    let second = lazy.next().unwrap().unwrap();
    assert_eq!(first.position, Position::new(0.0, 0.0, 0.0));
    assert_eq!(second.position, Position::new(0.0, 0.0, 1e-6));

    // a frame whose squares overflow is refused by the kinematics, with the row
    let vast = GridSpec {
        sizes: vec![1e200],
        radii: vec![0.008],
        step: 1e200,
    };
    assert_eq!(vast.row_count().unwrap(), 1);
    let e = generate(&vast).unwrap_err();
    assert!(
        matches!(e, DatasetError::Kinematics { row: 0, .. }),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "grid row 0: frame breadth B must be a positive, finite length in metres, got 1e200"
    );
}

#[test]
fn arange_iterator_is_exact_sized_and_matches_the_vec() {
    let mut it = Arange::new(0.5, 7.1, 0.3);
    assert_eq!(it.len(), 22);
    assert_eq!(it.clone().collect::<Vec<_>>(), arange(0.5, 7.1, 0.3));
    it.next();
    assert_eq!(it.size_hint(), (21, Some(21)));
    assert_eq!(Arange::new(1.0, 1.0, 0.5).len(), 0);
    assert_eq!(Arange::new(0.0, 1.0, f64::NAN).len(), 0);
    assert_eq!(Arange::new(0.0, f64::INFINITY, 1.0).len(), 0);
    assert_eq!(Arange::new(0.0, 1e30, 1e-10).len(), usize::MAX);
}

#[test]
fn bad_size_ranges_are_errors() {
    let cases = [
        ("1:7", "range '1:7' (FROM:TO:STEP): expected three numbers separated by ':', found 2 parts"),
        ("1:7:0.5:1", "range '1:7:0.5:1' (FROM:TO:STEP): expected three numbers separated by ':', found 4 parts"),
        ("a:7:0.5", "range 'a:7:0.5' (FROM:TO:STEP): FROM 'a' is not a finite number"),
        ("1::0.5", "range '1::0.5' (FROM:TO:STEP): TO '' is not a finite number"),
        ("1:7:inf", "range '1:7:inf' (FROM:TO:STEP): STEP 'inf' is not a finite number"),
        ("1:7:0", "range '1:7:0' (FROM:TO:STEP): STEP must be positive, got 0"),
        ("1:7:-0.5", "range '1:7:-0.5' (FROM:TO:STEP): STEP must be positive, got -0.5"),
        ("0:7:0.5", "range '0:7:0.5' (FROM:TO:STEP): FROM must be positive (frame sizes are lengths in metres), got 0"),
        ("7:1:0.5", "range '7:1:0.5' (FROM:TO:STEP): TO (1) must be greater than FROM (7): the range is empty (TO is exclusive)"),
        ("1:7:1e-300", "range '1:7:1e-300' (FROM:TO:STEP): gives 6.00e300 sizes, more than 10000 (the grid has sizes³ frames)"),
    ];
    for (text, want) in cases {
        assert_eq!(text.parse::<SizeRange>().unwrap_err().to_string(), want);
    }
    assert_eq!(
        "1:7:0.5".parse::<SizeRange>().unwrap().values(),
        GridSpec::default().sizes
    );
}

#[test]
fn standardiser_is_a_population_z_score() {
    let rows = vec![
        vec![1.0, 10.0, 5.0],
        vec![2.0, 20.0, 5.0],
        vec![3.0, 30.0, 5.0],
        vec![6.0, 40.0, 5.0],
    ];
    let s = Standardiser::fit(&rows);
    assert_eq!(s.columns(), 3);
    assert_eq!(s.mean, vec![3.0, 25.0, 5.0]);
    // population variance: mean of squared deviations, divided by n = 4
    let var0 = (4.0 + 1.0 + 0.0 + 9.0) / 4.0;
    let var1 = (225.0 + 25.0 + 25.0 + 225.0) / 4.0;
    assert!((s.scale[0] - f64::sqrt(var0)).abs() < 1e-15);
    assert!((s.scale[1] - f64::sqrt(var1)).abs() < 1e-12);
    // a constant column is only centred
    assert_eq!(s.scale[2], 1.0);

    let mut standardised: Vec<Vec<f64>> = rows.clone();
    for r in &mut standardised {
        s.apply(r);
    }
    for c in 0..2 {
        let col: Vec<f64> = standardised.iter().map(|r| r[c]).collect();
        let mean = col.iter().sum::<f64>() / 4.0;
        let var = col.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / 4.0;
        assert!(
            mean.abs() < 1e-15 && (var - 1.0).abs() < 1e-14,
            "column {c}"
        );
    }
    assert!(standardised.iter().all(|r| r[2] == 0.0));
    for (r, original) in standardised.iter_mut().zip(&rows) {
        s.invert(r);
        for (a, b) in r.iter().zip(original) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    // on the authors' targets: works with arrays, matches a direct computation
    let data = generate(&GridSpec::default()).unwrap();
    let targets: Vec<[f64; 4]> = data.iter().map(|s| s.targets()).collect();
    let s = Standardiser::fit(&targets);
    let n = targets.len() as f64;
    for c in 0..4 {
        let mean = targets.iter().map(|t| t[c]).sum::<f64>() / n;
        let var = targets.iter().map(|t| (t[c] - mean).powi(2)).sum::<f64>() / n;
        assert!((s.mean[c] - mean).abs() <= 1e-12 * mean.abs().max(1.0));
        assert!((s.scale[c] - var.sqrt()).abs() <= 1e-12 * var.sqrt());
    }
    let features: Vec<[f64; 6]> = data.iter().map(|s| s.features()).collect();
    let f = Standardiser::fit(&features);
    assert!(f.scale.iter().all(|&v| v > 0.5 && v != 1.0));
}

#[test]
fn standardiser_bad_input() {
    let empty: Vec<Vec<f64>> = vec![];
    assert_eq!(Standardiser::try_fit(&empty), Err(StandardiserError::Empty));
    assert_eq!(Standardiser::fit(&empty).columns(), 0);
    let ragged = vec![vec![1.0, 2.0], vec![1.0]];
    let e = Standardiser::try_fit(&ragged).unwrap_err();
    assert_eq!(
        e,
        StandardiserError::RaggedRow {
            row: 1,
            len: 1,
            expected: 2
        }
    );
    assert_eq!(e.to_string(), "row 1 has 1 columns but row 0 has 2");
    let nan = vec![vec![1.0, 2.0], vec![1.0, f64::NAN]];
    let e = Standardiser::try_fit(&nan).unwrap_err();
    assert!(matches!(
        e,
        StandardiserError::NonFinite {
            row: 1,
            column: 1,
            ..
        }
    ));
    assert_eq!(e.to_string(), "row 1, column 1: NaN is not a finite number");
    let panicked = std::panic::catch_unwind(|| {
        let s = Standardiser::fit(&[[1.0, 2.0]]);
        s.apply(&mut [1.0]);
    });
    assert!(
        panicked.is_err(),
        "a row of the wrong length must not be silently truncated"
    );
}

#[test]
fn split_is_seeded_disjoint_and_70_30() {
    let s = split(110_592, 0.3, 42);
    assert_eq!((s.train.len(), s.test.len()), (77_414, 33_178));
    let mut all: Vec<usize> = s.train.iter().chain(&s.test).copied().collect();
    all.sort_unstable();
    assert_eq!(all, (0..110_592).collect::<Vec<_>>());
    // the same seed gives the same split, another seed another
    assert_eq!(split(110_592, 0.3, 42), s);
    assert_ne!(split(110_592, 0.3, 43).test, s.test);
    // shuffled, not a block
    assert!(s.test.windows(2).filter(|w| w[1] == w[0] + 1).count() < 100);
    // the stream is ChaCha8 seeded from the u64: pin it, since training reproducibility
    // across versions depends on it
    let small = split(10, 0.3, 0);
    insta::assert_snapshot!(
        "split_10_rows_seed_0",
        format!("train {:?}\ntest {:?}", small.train, small.test)
    );
    assert_eq!(split(10, 0.3, 0).test.len(), 3);
    assert_eq!(split(0, 0.3, 0).test.len(), 0);
    assert_eq!(split(5, 0.0, 0).test.len(), 0);
    assert_eq!(split(5, 1.0, 0).train.len(), 0);
    for bad in [-0.1, 1.5, f64::NAN] {
        let e = try_split(10, bad, 0).unwrap_err();
        assert!(e
            .to_string()
            .starts_with("grid test_fraction: must be within [0, 1]"));
    }
}

// ---- the command line ----

fn run(args: &[&str]) -> std::process::Output {
    Command::new(BIN).args(args).output().unwrap()
}

#[test]
fn cli_default_writes_the_authors_grid_to_stdout() {
    let out = run(&["dataset"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stderr.is_empty());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 110_593);
    assert_eq!(text, csv_text(&generate(&GridSpec::default()).unwrap()));
}

#[test]
fn cli_out_writes_the_file_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("grid.csv");
    std::fs::write(&path, "old content").unwrap();
    let out = run(&[
        "dataset",
        "--out",
        path.to_str().unwrap(),
        "--sizes",
        "1:3:1",
        "--step",
        "0.5",
        "--radii",
        "0.008,0.01",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stdout.is_empty(), "--out must not also write to stdout");
    let expected = GridSpec {
        sizes: vec![1.0, 2.0],
        radii: vec![0.008, 0.01],
        step: 0.5,
    };
    assert_eq!(read_csv(&path).unwrap(), generate(&expected).unwrap());
    // (2 + 4 targets per axis)³ · 2 radii
    assert_eq!(read_csv(&path).unwrap().len(), 6 * 6 * 6 * 2);
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1, "temporary file left behind");

    // a failed write leaves no file
    let bad = dir.path().join("no-such-dir").join("grid.csv");
    let out = run(&["dataset", "--out", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.starts_with(&format!("error: writing {}: ", bad.display())),
        "{err}"
    );
    assert!(!bad.exists());
}

#[test]
fn cli_bad_options_are_clear_errors() {
    let cases: [(&[&str], &str); 10] = [
        (
            &["--sizes", "7:1:0.5"],
            "TO (1) must be greater than FROM (7)",
        ),
        (
            &["--sizes", "1:7"],
            "expected three numbers separated by ':', found 2 parts",
        ),
        (&["--sizes", "-1:7:1"], "FROM must be positive"),
        (
            &["--step", "0"],
            "must be a positive, finite length in metres, got 0",
        ),
        (&["--step", "one"], "'one' is not a number"),
        (
            &["--radii", "0.008,-1"],
            "must be a positive, finite length in metres, got -1",
        ),
        (
            &["--step", "1e-4"],
            "the grid would have about 9.11e16 rows",
        ),
        (&["--sizes", "1:1e9:0.5"], "more than 10000"),
        (
            &["--step", "-1e300"],
            "must be a positive, finite length in metres, got -1e300",
        ),
        (
            &["--radii", "-0.008"],
            "must be a positive, finite length in metres, got -0.008",
        ),
    ];
    for (args, want) in cases {
        let mut all = vec!["dataset"];
        all.extend_from_slice(args);
        let out = run(&all);
        assert!(!out.status.success(), "{args:?}");
        assert!(out.stdout.is_empty(), "{args:?} wrote data");
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(err.contains(want), "{args:?}: {err}");
        if !err.contains("the grid would have") {
            assert!(
                err.contains(args[0]),
                "{args:?}: the message must name the option: {err}"
            );
        }
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn cli_closed_pipe_is_not_an_error() {
    let mut child = Command::new(BIN)
        .arg("dataset")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 64];
    stdout.read_exact(&mut first).unwrap();
    assert!(first.starts_with(b"x,y,z,b,d,h,r,theta0"));
    drop(stdout); // like `| head -c 64`
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(out.status.success(), "exit {:?}: {err}", out.status);
    assert!(err.is_empty(), "{err}");
}

#[test]
fn cli_output_parses_back_to_the_same_rows() {
    let out = run(&["dataset", "--sizes", "1.25:2.5:0.6", "--step", "0.35"]);
    assert!(out.status.success());
    let rows = read_csv_from(out.stdout.as_slice(), Path::new("stdout")).unwrap();
    let spec = GridSpec {
        sizes: "1.25:2.5:0.6".parse::<SizeRange>().unwrap().values(),
        radii: vec![PAPER_DRUM_RADIUS],
        step: 0.35,
    };
    assert_eq!(rows, generate(&spec).unwrap());
    // every row is a true IK solution
    for s in &rows {
        let robot = Robot::point(s.frame, s.drum_radius).unwrap();
        let p: Position = robot.forward(s.rotations).unwrap();
        // arange(0, 2.45, 0.35) has 8 values (float overshoot), the last a hair below H:
        // at pulley height FK is ill-conditioned (see `Robot::forward`).
        let limit = if s.frame.height - s.position.z < 1e-6 {
            1e-6
        } else {
            1e-9
        };
        assert!(p.distance(&s.position) < limit, "{s:?} -> {p:?}");
    }
}
