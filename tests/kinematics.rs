//! The robot's kinematics against independent truths: the paper's equations written out
//! again here, a golden sample computed by numpy (fixtures/kinematics/make_golden.py),
//! geometric symmetries, and the inverse/forward round trip over the authors' whole grid.

use std::path::Path;

use tflite_rs::dataset::{arange, generate, GridSpec};
use tflite_rs::kinematics::{
    Axis, BoxBody, DrumRotations, Frame, KinematicsError, Position, Robot, MEET_TOLERANCE,
    PAPER_DRUM_RADIUS,
};

fn robot(b: f64, d: f64, h: f64) -> Robot {
    Robot::point(Frame::new(b, d, h).unwrap(), PAPER_DRUM_RADIUS).unwrap()
}

/// `|a − b| ≤ 1e-9 · max(|a|, |b|)`, exact equality for zeros.
fn close_relative(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// The four frames used for off-grid checks: tiny, large, flat, tall, irrational-ish.
const FRAMES: [(f64, f64, f64); 5] = [
    (1.0, 1.0, 1.0),
    (6.5, 6.5, 6.5),
    (2.0, 3.5, 5.0),
    (0.37, 11.2, 0.9),
    (std::f64::consts::PI, std::f64::consts::E, 1.618),
];

/// A deterministic spread of points inside a frame, including its faces.
fn interior_points(frame: Frame) -> Vec<Position> {
    let ticks = [0.0, 0.013, 0.25, 0.5, 0.618, 0.97, 1.0];
    let mut out = Vec::new();
    for &u in &ticks {
        for &v in &ticks {
            for &w in &ticks {
                out.push(Position::new(
                    u * frame.breadth,
                    v * frame.depth,
                    w * frame.height,
                ));
            }
        }
    }
    out
}

#[test]
fn cable_lengths_follow_the_papers_equations() {
    for (b, d, h) in FRAMES {
        let robot = robot(b, d, h);
        for p in interior_points(robot.frame()) {
            let (x, y, z) = (p.x, p.y, p.z);
            let expected = [
                (x * x + y * y + (h - z) * (h - z)).sqrt(),
                (x * x + (d - y) * (d - y) + (h - z) * (h - z)).sqrt(),
                ((b - x) * (b - x) + (d - y) * (d - y) + (h - z) * (h - z)).sqrt(),
                ((b - x) * (b - x) + y * y + (h - z) * (h - z)).sqrt(),
            ];
            let got = robot.cable_lengths(p).unwrap().0;
            for i in 0..4 {
                assert!(
                    close_relative(got[i], expected[i]),
                    "cable L{} at {p:?} in {b}x{d}x{h}: {} vs {}",
                    i + 1,
                    got[i],
                    expected[i]
                );
            }
            let home = 0.5 * (b * b + d * d).sqrt();
            let theta = robot.inverse(p).unwrap().0;
            for i in 0..4 {
                let want = (expected[i] - home) / PAPER_DRUM_RADIUS;
                assert!(
                    (theta[i] - want).abs() <= 1e-9 * want.abs().max(1.0),
                    "theta{i} at {p:?}: {} vs {want}",
                    theta[i]
                );
            }
        }
    }
}

#[test]
fn home_is_the_top_centre_and_needs_no_rotation() {
    for (b, d, h) in FRAMES {
        let robot = robot(b, d, h);
        assert_eq!(robot.home(), Position::new(b / 2.0, d / 2.0, h));
        assert_eq!(robot.home_cable_length(), 0.5 * (b * b + d * d).sqrt());
        assert_eq!(
            robot.inverse(robot.home()).unwrap(),
            DrumRotations([0.0; 4])
        );
        let back = robot.forward(DrumRotations([0.0; 4])).unwrap();
        // At pulley height z is a square root of rounding noise: ~sqrt(1e-16 · L²).
        assert!(back.distance(&robot.home()) < 1e-6, "{back:?}");
        assert!((back.x - b / 2.0).abs() < 1e-15 && (back.y - d / 2.0).abs() < 1e-15);
    }
}

#[test]
fn round_trip_over_the_whole_authors_grid() {
    let samples = generate(&GridSpec::default()).unwrap();
    assert_eq!(samples.len(), 110_592);
    let mut worst = 0.0f64;
    for s in &samples {
        let robot = Robot::point(s.frame, s.drum_radius).unwrap();
        let back = robot.forward(s.rotations).unwrap();
        let error = back.distance(&s.position);
        worst = worst.max(error);
        assert!(error < 1e-9, "{s:?} came back as {back:?} ({error} m)");
        // and the clamped variant agrees without clamping
        let (clamped, was_clamped) = robot.forward_clamped(s.rotations);
        assert!(!was_clamped);
        assert!(clamped.distance(&s.position) < 1e-9);
    }
    eprintln!("worst IK→FK position error over the grid: {worst:e} m");
}

#[test]
fn round_trip_off_the_grid_and_with_other_radii() {
    for (b, d, h) in FRAMES {
        for r in [0.001, 0.008, 0.009, 0.010, 0.25] {
            let robot = Robot::point(Frame::new(b, d, h).unwrap(), r).unwrap();
            for p in interior_points(robot.frame()) {
                let theta = robot.inverse(p).unwrap();
                let back = robot.forward(theta).unwrap();
                // Near pulley height z is ill-conditioned (documented on `forward`).
                let limit = if h - p.z < 0.05 { 1e-6 } else { 1e-9 };
                assert!(
                    back.distance(&p) < limit,
                    "{p:?} in {b}x{d}x{h}, r={r}: {back:?}"
                );
                // forward's output is always accepted by inverse
                robot.inverse(back).unwrap();
            }
        }
    }
}

/// Golden rows: numpy's reproduction of the authors' computation.
struct Golden {
    kind: String,
    index: i64,
    position: Position,
    frame: Frame,
    r: f64,
    body: BoxBody,
    theta: [f64; 4],
    line: usize,
}

fn golden() -> Vec<Golden> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/kinematics/golden.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "kind,index,x,y,z,b,d,h,r,bb,bd,bh,theta0,theta1,theta2,theta3"
    );
    lines
        .enumerate()
        .map(|(i, line)| {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), 16, "golden line {}", i + 2);
            let v: Vec<f64> = f[2..].iter().map(|s| s.parse().unwrap()).collect();
            Golden {
                kind: f[0].to_string(),
                index: f[1].parse().unwrap(),
                position: Position::new(v[0], v[1], v[2]),
                frame: Frame::new(v[3], v[4], v[5]).unwrap(),
                r: v[6],
                body: BoxBody {
                    half_breadth: v[7],
                    half_depth: v[8],
                    height: v[9],
                },
                theta: [v[10], v[11], v[12], v[13]],
                line: i + 2,
            }
        })
        .collect()
}

#[test]
fn golden_numpy_sample_matches_to_1e9_relative() {
    let rows = golden();
    let grid = generate(&GridSpec::default()).unwrap();
    let mut kinds = std::collections::BTreeMap::new();
    for g in &rows {
        *kinds.entry(g.kind.as_str()).or_insert(0) += 1;
        let robot = Robot::with_box(g.frame, g.r, g.body).unwrap();
        let theta = robot.inverse(g.position).unwrap().0;
        for (i, (ours, numpy)) in theta.iter().zip(g.theta).enumerate() {
            assert!(
                close_relative(*ours, numpy),
                "golden line {} ({}): theta{i} = {ours} but numpy says {numpy}",
                g.line,
                g.kind,
            );
        }
        if g.kind == "grid" {
            // The data set's row at that index is the same target with the same rotations.
            let s = &grid[g.index as usize];
            assert_eq!(s.position, g.position, "golden line {}", g.line);
            assert_eq!(s.frame, g.frame, "golden line {}", g.line);
            assert_eq!(s.drum_radius, g.r);
            for i in 0..4 {
                assert!(close_relative(s.rotations.0[i], g.theta[i]));
            }
        }
        if g.kind == "home" {
            assert_eq!(g.position, robot.home());
        }
    }
    for (kind, at_least) in [
        ("grid", 60),
        ("corner", 8),
        ("floor", 4),
        ("home", 2),
        ("offgrid", 8),
        ("box", 8),
    ] {
        assert!(
            kinds.get(kind).copied().unwrap_or(0) >= at_least,
            "golden file has too few '{kind}' rows: {kinds:?}"
        );
    }
}

#[test]
fn box_robot_with_no_body_is_the_point_robot_bit_for_bit() {
    for s in generate(&GridSpec::default()).unwrap() {
        let point = Robot::point(s.frame, s.drum_radius).unwrap();
        let boxed = Robot::with_box(s.frame, s.drum_radius, BoxBody::POINT).unwrap();
        assert_eq!(boxed.home(), point.home());
        assert_eq!(boxed.inverse(s.position), point.inverse(s.position));
        assert_eq!(boxed.forward(s.rotations), point.forward(s.rotations));
    }
}

#[test]
fn box_robot_follows_the_supplementary_equations() {
    let bodies = [
        BoxBody {
            half_breadth: 0.1,
            half_depth: 0.2,
            height: 0.3,
        },
        BoxBody {
            half_breadth: 0.45,
            half_depth: 0.05,
            height: 0.9,
        },
        BoxBody {
            half_breadth: 0.0,
            half_depth: 0.3,
            height: 0.0,
        },
    ];
    for (b, d, h) in [(1.0, 1.0, 1.0), (2.0, 3.5, 5.0), (6.5, 4.0, 2.5)] {
        let frame = Frame::new(b, d, h).unwrap();
        for body in bodies {
            let robot = Robot::with_box(frame, PAPER_DRUM_RADIUS, body).unwrap();
            let (bb, bd, bh) = (body.half_breadth, body.half_depth, body.height);
            assert_eq!(robot.home().z, h - bh);
            assert!((robot.home().x - b / 2.0).abs() < 1e-15);
            assert!((robot.home().y - d / 2.0).abs() < 1e-15);
            let lengths = |x: f64, y: f64, z: f64| {
                let up = (h - bh - z) * (h - bh - z);
                [
                    ((x - bb).powi(2) + (y - bd).powi(2) + up).sqrt(),
                    ((x - bb).powi(2) + (d - bd - y).powi(2) + up).sqrt(),
                    ((b - bb - x).powi(2) + (d - bd - y).powi(2) + up).sqrt(),
                    ((b - bb - x).powi(2) + (y - bd).powi(2) + up).sqrt(),
                ]
            };
            let home = lengths(b / 2.0, d / 2.0, h - bh);
            for &u in &[0.0, 0.2, 0.5, 0.77, 1.0] {
                for &v in &[0.0, 0.31, 0.5, 1.0] {
                    for &w in &[0.0, 0.4, 0.99] {
                        // (b + 1·(B − 2b) can round past B − b: keep to the reach)
                        let p = Position::new(
                            (bb + u * (b - 2.0 * bb)).min(b - bb),
                            (bd + v * (d - 2.0 * bd)).min(d - bd),
                            w * (h - bh),
                        );
                        let l = lengths(p.x, p.y, p.z);
                        let theta = robot.inverse(p).unwrap().0;
                        for i in 0..4 {
                            let want = (l[i] - home[i]) / PAPER_DRUM_RADIUS;
                            assert!(
                                (theta[i] - want).abs() <= 1e-9 * want.abs().max(1.0),
                                "box {body:?} at {p:?}: theta{i} {} vs {want}",
                                theta[i]
                            );
                        }
                        // FK by the supplementary's formulas for x and y
                        let got = robot.forward(DrumRotations(theta)).unwrap();
                        let s: Vec<f64> = l.iter().map(|v| v * v).collect();
                        let y = 0.5 * ((s[0] - s[1]) / (d - 2.0 * bd) + d);
                        let x = 0.5 * ((s[1] - s[2]) / (b - 2.0 * bb) + b);
                        assert!((got.x - x).abs() < 1e-9 && (got.y - y).abs() < 1e-9);
                        assert!(got.distance(&p) < 1e-9, "{p:?} -> {got:?}");
                    }
                }
            }
        }
    }
}

/// Pole layout: P1 (0,0), P2 (0,D), P3 (B,D), P4 (B,0). Reflecting through the centre
/// (x→B−x and y→D−y) swaps P1↔P3 and P2↔P4: θ0↔θ2 and θ1↔θ3 (the 1-based
/// "θ1↔θ3, θ2↔θ4"). Mirroring only x swaps P1↔P4, P2↔P3; only y swaps P1↔P2, P3↔P4.
#[test]
fn symmetry_of_the_pole_layout() {
    let check = |robot: &Robot, p: Position, q: Position, perm: [usize; 4], what: &str| {
        let a = robot.inverse(p).unwrap().0;
        let b = robot.inverse(q).unwrap().0;
        for i in 0..4 {
            assert!(
                (a[i] - b[perm[i]]).abs() <= 1e-9 * a[i].abs().max(1.0),
                "{what}: theta{i} at {p:?} = {} but theta{} at {q:?} = {}",
                a[i],
                perm[i],
                b[perm[i]]
            );
        }
    };
    for s in generate(&GridSpec::default()).unwrap().iter().step_by(7) {
        let robot = Robot::point(s.frame, s.drum_radius).unwrap();
        let (b, d) = (s.frame.breadth, s.frame.depth);
        let p = s.position;
        let both = Position::new(b - p.x, d - p.y, p.z);
        check(&robot, p, both, [2, 3, 0, 1], "x→B−x, y→D−y");
        check(
            &robot,
            p,
            Position::new(b - p.x, p.y, p.z),
            [3, 2, 1, 0],
            "x→B−x",
        );
        check(
            &robot,
            p,
            Position::new(p.x, d - p.y, p.z),
            [1, 0, 3, 2],
            "y→D−y",
        );
    }
    // and it is not the other pairing: θ0↔θ1 under the central reflection fails
    let robot = robot(2.0, 3.0, 4.0);
    let a = robot.inverse(Position::new(0.2, 0.3, 1.0)).unwrap().0;
    let b = robot.inverse(Position::new(1.8, 2.7, 1.0)).unwrap().0;
    assert!((a[0] - b[2]).abs() < 1e-9 && (a[0] - b[1]).abs() > 1.0);
}

#[test]
fn forward_clamped_reports_clamping() {
    let robot = robot(2.0, 2.0, 2.0);
    // Every cable wound in by 0.5 m: L1..L3 cannot meet below the pulleys.
    let short = DrumRotations([-0.5 / PAPER_DRUM_RADIUS; 4]);
    assert!(matches!(
        robot.forward(short),
        Err(KinematicsError::CablesCannotMeet { height_squared }) if height_squared < 0.0
    ));
    let (p, clamped) = robot.forward_clamped(short);
    assert!(clamped);
    assert_eq!(p.z, 2.0);
    assert!(p.x.is_finite() && p.y.is_finite());
    // slightly inconsistent rotations (a network's prediction): no error, no clamp
    let mut theta = robot.inverse(Position::new(0.5, 1.2, 0.7)).unwrap();
    theta.0[3] += 0.01;
    let (p, clamped) = robot.forward_clamped(theta);
    assert!(!clamped);
    assert!(p.distance(&Position::new(0.5, 1.2, 0.7)) < 1e-9);
    assert!(matches!(
        robot.forward(theta),
        Err(KinematicsError::InconsistentCable { cable: 3, .. })
    ));
}

#[test]
fn bad_frames_and_radii_are_errors_with_their_values() {
    for (b, d, h, axis, value) in [
        (0.0, 1.0, 1.0, Axis::X, 0.0),
        (1.0, -2.0, 1.0, Axis::Y, -2.0),
        (1.0, 1.0, f64::INFINITY, Axis::Z, f64::INFINITY),
    ] {
        assert_eq!(
            Frame::new(b, d, h),
            Err(KinematicsError::InvalidFrame { axis, value })
        );
    }
    assert!(matches!(
        Frame::new(1.0, f64::NAN, 1.0),
        Err(KinematicsError::InvalidFrame { axis: Axis::Y, value }) if value.is_nan()
    ));
    // a frame built by hand is checked too
    let hand = Frame {
        breadth: 1.0,
        depth: 1.0,
        height: -1.0,
    };
    assert_eq!(
        Robot::point(hand, 0.008).unwrap_err(),
        KinematicsError::InvalidFrame {
            axis: Axis::Z,
            value: -1.0
        }
    );
    // squares that overflow
    assert!(matches!(
        Robot::point(Frame::new(1e200, 1.0, 1.0).unwrap(), 0.008),
        Err(KinematicsError::InvalidFrame { axis: Axis::X, .. })
    ));
    let frame = Frame::new(1.0, 1.0, 1.0).unwrap();
    for r in [0.0, -0.008, f64::INFINITY] {
        assert_eq!(
            Robot::point(frame, r),
            Err(KinematicsError::InvalidDrumRadius { value: r })
        );
    }
    let e = Robot::point(frame, 0.0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "drum radius r must be a positive, finite length in metres, got 0"
    );
}

#[test]
fn bad_bodies_are_errors_with_their_values() {
    let frame = Frame::new(2.0, 3.0, 4.0).unwrap();
    let body = |b, d, h| BoxBody {
        half_breadth: b,
        half_depth: d,
        height: h,
    };
    assert_eq!(
        Robot::with_box(frame, 0.008, body(-0.1, 0.0, 0.0)),
        Err(KinematicsError::InvalidBody {
            axis: Axis::X,
            value: -0.1
        })
    );
    assert!(matches!(
        Robot::with_box(frame, 0.008, body(0.0, f64::NAN, 0.0)),
        Err(KinematicsError::InvalidBody { axis: Axis::Y, value }) if value.is_nan()
    ));
    assert_eq!(
        Robot::with_box(frame, 0.008, body(1.0, 0.0, 0.0)),
        Err(KinematicsError::BodyLargerThanFrame {
            axis: Axis::X,
            body: 2.0,
            frame: 2.0
        })
    );
    assert_eq!(
        Robot::with_box(frame, 0.008, body(0.0, 1.6, 0.0)),
        Err(KinematicsError::BodyLargerThanFrame {
            axis: Axis::Y,
            body: 3.2,
            frame: 3.0
        })
    );
    let e = Robot::with_box(frame, 0.008, body(0.0, 0.0, 4.5)).unwrap_err();
    assert_eq!(
        e,
        KinematicsError::BodyLargerThanFrame {
            axis: Axis::Z,
            body: 4.5,
            frame: 4.0
        }
    );
    assert_eq!(
        e.to_string(),
        "box does not fit in the frame along z: h = 4.5 m is not less than the height H = 4 m"
    );
}

#[test]
fn targets_outside_the_reach_are_errors_with_their_values() {
    let robot = robot(2.0, 3.0, 4.0);
    let cases = [
        (Position::new(-0.001, 1.0, 1.0), Axis::X, -0.001, 0.0, 2.0),
        (Position::new(2.5, 1.0, 1.0), Axis::X, 2.5, 0.0, 2.0),
        (Position::new(1.0, 3.0001, 1.0), Axis::Y, 3.0001, 0.0, 3.0),
        (Position::new(1.0, 1.0, -1.0), Axis::Z, -1.0, 0.0, 4.0),
        (Position::new(1.0, 1.0, 4.2), Axis::Z, 4.2, 0.0, 4.0),
    ];
    for (p, axis, value, min, max) in cases {
        let want = KinematicsError::TargetOutsideFrame {
            axis,
            value,
            min,
            max,
        };
        assert_eq!(robot.inverse(p), Err(want));
        assert_eq!(robot.cable_lengths(p), Err(want));
    }
    assert_eq!(
        robot
            .inverse(Position::new(2.5, 1.0, 1.0))
            .unwrap_err()
            .to_string(),
        "target x = 2.5 m is outside the reachable range [0, 2] m"
    );
    for (p, axis) in [
        (Position::new(f64::NAN, 1.0, 1.0), Axis::X),
        (Position::new(1.0, f64::NEG_INFINITY, 1.0), Axis::Y),
        (Position::new(1.0, 1.0, f64::INFINITY), Axis::Z),
    ] {
        assert!(matches!(
            robot.inverse(p),
            Err(KinematicsError::NonFiniteTarget { axis: a, .. }) if a == axis
        ));
    }
    // the box robot's reach is smaller by its body
    let boxed = Robot::with_box(
        Frame::new(2.0, 3.0, 4.0).unwrap(),
        0.008,
        BoxBody {
            half_breadth: 0.25,
            half_depth: 0.5,
            height: 1.0,
        },
    )
    .unwrap();
    assert_eq!(boxed.reach(), [(0.25, 1.75), (0.5, 2.5), (0.0, 3.0)]);
    assert_eq!(
        boxed.inverse(Position::new(0.1, 1.0, 1.0)),
        Err(KinematicsError::TargetOutsideFrame {
            axis: Axis::X,
            value: 0.1,
            min: 0.25,
            max: 1.75
        })
    );
    assert!(matches!(
        boxed.inverse(Position::new(1.0, 1.0, 3.5)),
        Err(KinematicsError::TargetOutsideFrame { axis: Axis::Z, max, .. }) if max == 3.0
    ));
    // the corners of the reach are fine
    for p in [Position::new(0.25, 0.5, 0.0), Position::new(1.75, 2.5, 3.0)] {
        boxed.inverse(p).unwrap();
    }
}

#[test]
fn impossible_rotations_are_errors_with_their_values() {
    let robot = robot(2.0, 3.0, 4.0);
    let home = robot.home_cable_length();
    let r = PAPER_DRUM_RADIUS;

    let mut theta = [0.0; 4];
    theta[2] = f64::NAN;
    assert!(matches!(
        robot.forward(DrumRotations(theta)),
        Err(KinematicsError::NonFiniteRotation { cable: 2, value }) if value.is_nan()
    ));
    theta[2] = f64::INFINITY;
    assert_eq!(
        robot.forward(DrumRotations(theta)),
        Err(KinematicsError::NonFiniteRotation {
            cable: 2,
            value: f64::INFINITY
        })
    );

    let unwind = -(home + 0.5) / r;
    let e = robot
        .forward(DrumRotations([0.0, unwind, 0.0, 0.0]))
        .unwrap_err();
    assert!(
        matches!(e, KinematicsError::NegativeCableLength { cable: 1, length } if (length + 0.5).abs() < 1e-12),
        "{e:?}"
    );
    assert!(e
        .to_string()
        .starts_with("rotation of drum 2 (theta1) unwinds cable L2 to a negative length"));

    // longer than pulley-to-far-floor-corner
    let max = (2.0f64 * 2.0 + 3.0 * 3.0 + 4.0 * 4.0).sqrt();
    let e = robot
        .forward(DrumRotations([(max + 1.0 - home) / r, 0.0, 0.0, 0.0]))
        .unwrap_err();
    assert!(
        matches!(e, KinematicsError::CableTooLong { cable: 0, max: m, .. } if (m - max).abs() < 1e-12),
        "{e:?}"
    );
    // absurd rotations are caught before any square overflows
    assert!(matches!(
        robot.forward(DrumRotations([1e300, 1e300, 1e300, 1e300])),
        Err(KinematicsError::CableTooLong { cable: 0, .. })
    ));

    // cables too short to meet
    let e = robot
        .forward(DrumRotations([-0.9 * home / r; 4]))
        .unwrap_err();
    assert!(
        matches!(e, KinematicsError::CablesCannotMeet { height_squared } if height_squared < 0.0),
        "{e:?}"
    );

    // the cables meet, but outside the poles: L1 long, L2 short pulls x below 0
    let outside = robot.cable_lengths(Position::new(0.0, 1.0, 1.0)).unwrap().0;
    let l2 = outside[1] * 0.8;
    let theta = [
        (outside[0] - home) / r,
        (l2 - home) / r,
        (outside[2] * 1.2 - home) / r,
        0.0,
    ];
    assert!(matches!(
        robot.forward(DrumRotations(theta)),
        Err(KinematicsError::PositionOutsideFrame { axis: Axis::X, value, .. }) if value < 0.0
    ));

    // the cables meet below the floor
    let low = robot.cable_lengths(Position::new(1.0, 1.5, 0.0)).unwrap().0;
    let deeper: Vec<f64> = low
        .iter()
        .map(|l| ((l * l) + 0.5 * 0.5 + 2.0 * 4.0 * 0.5).sqrt())
        .collect(); // (H − z)² grows from 16 to 20.25: z = −0.5
    let theta: Vec<f64> = deeper.iter().map(|l| (l - home) / r).collect();
    let e = robot
        .forward(DrumRotations([theta[0], theta[1], theta[2], theta[3]]))
        .unwrap_err();
    assert!(
        matches!(e, KinematicsError::PositionOutsideFrame { axis: Axis::Z, value, min, .. } if (value + 0.5).abs() < 1e-9 && min == 0.0),
        "{e:?}"
    );

    // the fourth cable does not reach where the others meet
    let mut theta = robot.inverse(Position::new(0.5, 0.5, 0.5)).unwrap();
    theta.0[3] += 1e-3; // 8 µm of cable: well above MEET_TOLERANCE · 4 m
    let e = robot.forward(theta).unwrap_err();
    assert!(
        matches!(e, KinematicsError::InconsistentCable { cable: 3, length, expected }
            if (length - expected - 1e-3 * r).abs() < 1e-12),
        "{e:?}"
    );
    assert!(1e-3 * r > MEET_TOLERANCE * 4.0);
    // but rounding-level disagreement is accepted
    let mut theta = robot.inverse(Position::new(0.5, 0.5, 0.5)).unwrap();
    theta.0[3] += 1e-10;
    robot.forward(theta).unwrap();
}

#[test]
fn every_error_has_a_message_with_its_values() {
    let errors = [
        KinematicsError::InvalidFrame {
            axis: Axis::Y,
            value: -1.5,
        },
        KinematicsError::InvalidDrumRadius { value: 0.0 },
        KinematicsError::InvalidBody {
            axis: Axis::Z,
            value: -0.25,
        },
        KinematicsError::BodyLargerThanFrame {
            axis: Axis::X,
            body: 3.0,
            frame: 2.0,
        },
        KinematicsError::NonFiniteTarget {
            axis: Axis::Z,
            value: f64::NAN,
        },
        KinematicsError::TargetOutsideFrame {
            axis: Axis::Y,
            value: 7.0,
            min: 0.0,
            max: 6.5,
        },
        KinematicsError::NonFiniteRotation {
            cable: 3,
            value: f64::INFINITY,
        },
        KinematicsError::NegativeCableLength {
            cable: 0,
            length: -0.25,
        },
        KinematicsError::CableTooLong {
            cable: 1,
            length: 12.5,
            max: 9.75,
        },
        KinematicsError::PositionOutsideFrame {
            axis: Axis::X,
            value: -0.5,
            min: 0.0,
            max: 2.0,
        },
        KinematicsError::CablesCannotMeet {
            height_squared: -0.125,
        },
        KinematicsError::InconsistentCable {
            cable: 3,
            length: 1.5,
            expected: 1.25,
        },
    ];
    let text: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
    insta::assert_snapshot!("kinematics_error_messages", text.join("\n"));
}

#[test]
fn arange_matches_numpy() {
    // numpy.arange(1, 7, 0.5), arange(0, 6.5, 1) and a case where numpy's fill differs from
    // start + i*step (numpy steps by (start + step) − start).
    assert_eq!(arange(1.0, 7.0, 0.5).len(), 12);
    assert_eq!(
        arange(0.0, 6.5, 1.0),
        vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    );
    assert_eq!(arange(0.0, 1.0, 1.0), vec![0.0]);
    assert!(arange(2.0, 1.0, 0.5).is_empty());
    // numpy 2.4 `np.arange(a, b, c).tolist()`
    assert_eq!(arange(0.1, 1.0, 0.3), vec![0.1, 0.4, 0.7000000000000001]);
    assert_eq!(
        arange(0.2, 2.3, 0.7),
        vec![0.2, 0.8999999999999999, 1.5999999999999999]
    );
    assert_eq!(
        arange(1.0, 2.0, 1.0 / 3.0),
        vec![1.0, 1.3333333333333333, 1.6666666666666665]
    );
    #[rustfmt::skip]
    let numpy = vec![
        0.5, 0.8, 1.1, 1.4000000000000001, 1.7000000000000002, 2.0, 2.3000000000000003,
        2.6000000000000005, 2.9000000000000004, 3.2, 3.5000000000000004, 3.8000000000000007,
        4.1000000000000005, 4.4, 4.700000000000001, 5.000000000000001, 5.300000000000001,
        5.6000000000000005, 5.9, 6.200000000000001, 6.500000000000001, 6.800000000000001,
    ];
    assert_eq!(arange(0.5, 7.1, 0.3), numpy);
    // start + i*step would differ from numpy here
    assert_ne!(
        (0..22).map(|i| 0.5 + i as f64 * 0.3).collect::<Vec<_>>(),
        numpy
    );
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    /// Any f64 at all, biased towards the values that break code: NaN, ±inf, ±0, huge, tiny.
    fn hostile() -> impl Strategy<Value = f64> {
        prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(0.0),
            Just(-0.0),
            Just(f64::MAX),
            Just(f64::MIN_POSITIVE),
            Just(1e-300),
            -10.0..20.0f64,
            any::<f64>(),
        ]
    }

    fn valid_robot() -> impl Strategy<Value = Robot> {
        (
            0.05..30.0f64,
            0.05..30.0f64,
            0.05..30.0f64,
            1e-3..0.5f64,
            0.0..0.49f64,
            0.0..0.49f64,
            0.0..0.98f64,
            any::<bool>(),
        )
            .prop_map(|(b, d, h, r, fb, fd, fh, boxed)| {
                let frame = Frame::new(b, d, h).unwrap();
                let body = if boxed {
                    BoxBody {
                        half_breadth: fb * b,
                        half_depth: fd * d,
                        height: fh * h,
                    }
                } else {
                    BoxBody::POINT
                };
                Robot::with_box(frame, r, body).unwrap()
            })
    }

    fn target_in(robot: &Robot, u: f64, v: f64, w: f64) -> Position {
        let [(x0, x1), (y0, y1), (z0, z1)] = robot.reach();
        Position::new(
            (x0 + u * (x1 - x0)).min(x1),
            (y0 + v * (y1 - y0)).min(y1),
            (z0 + w * (z1 - z0)).min(z1),
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn inverse_then_forward_returns_the_target(
            robot in valid_robot(), u in 0.0..=1.0f64, v in 0.0..=1.0f64, w in 0.0..=1.0f64,
        ) {
            let p = target_in(&robot, u, v, w);
            let theta = robot.inverse(p).unwrap();
            prop_assert!(theta.0.iter().all(|t| t.is_finite()));
            let back = robot.forward(theta).unwrap();
            let f = robot.frame();
            let scale = f.breadth.max(f.depth).max(f.height);
            // ill-conditioned only right under the pulleys
            let gap = robot.reach()[2].1 - p.z;
            let limit = if gap < 1e-3 * scale { 1e-6 * scale } else { 1e-9 * scale };
            prop_assert!(back.distance(&p) < limit, "{:?} -> {:?}", p, back);
            prop_assert!(robot.inverse(back).is_ok());
        }

        #[test]
        fn central_reflection_swaps_opposite_drums(
            robot in valid_robot(), u in 0.0..=1.0f64, v in 0.0..=1.0f64, w in 0.0..=1.0f64,
        ) {
            let p = target_in(&robot, u, v, w);
            let q = target_in(&robot, 1.0 - u, 1.0 - v, w);
            let a = robot.inverse(p).unwrap().0;
            let b = robot.inverse(q).unwrap().0;
            let tolerance = 1e-9 * robot.home_cable_length().max(1.0) / robot.drum_radius();
            for (i, j) in [(0, 2), (1, 3), (2, 0), (3, 1)] {
                prop_assert!((a[i] - b[j]).abs() <= tolerance, "theta{} {} vs theta{} {}", i, a[i], j, b[j]);
            }
        }

        #[test]
        fn hostile_geometry_is_an_error_or_a_working_robot(
            b in hostile(), d in hostile(), h in hostile(), r in hostile(),
            bb in hostile(), bd in hostile(), bh in hostile(),
        ) {
            let frame = Frame { breadth: b, depth: d, height: h };
            let body = BoxBody { half_breadth: bb, half_depth: bd, height: bh };
            if let Ok(robot) = Robot::with_box(frame, r, body) {
                prop_assert!(robot.home_cable_length().is_finite());
                let theta = robot.inverse(robot.home()).unwrap();
                prop_assert!(theta.0.iter().all(|t| t.is_finite()));
            }
        }

        #[test]
        fn hostile_targets_never_give_nan(
            robot in valid_robot(), x in hostile(), y in hostile(), z in hostile(),
        ) {
            match robot.inverse(Position::new(x, y, z)) {
                Ok(theta) => prop_assert!(theta.0.iter().all(|t| t.is_finite())),
                Err(e) => prop_assert!(!e.to_string().is_empty()),
            }
        }

        #[test]
        fn hostile_rotations_give_an_error_or_a_reachable_position(
            robot in valid_robot(),
            t0 in hostile(), t1 in hostile(), t2 in hostile(), t3 in hostile(),
        ) {
            if let Ok(p) = robot.forward(DrumRotations([t0, t1, t2, t3])) {
                let [(x0, x1), (y0, y1), (z0, z1)] = robot.reach();
                prop_assert!((x0..=x1).contains(&p.x) && (y0..=y1).contains(&p.y) && (z0..=z1).contains(&p.z), "{:?}", p);
                prop_assert!(robot.inverse(p).is_ok());
            }
            // the clamped variant never panics either
            let _ = robot.forward_clamped(DrumRotations([t0, t1, t2, t3]));
        }

        #[test]
        fn near_rotations_round_trip(
            robot in valid_robot(), u in 0.0..=1.0f64, v in 0.0..=1.0f64, w in 0.0..0.999f64,
            noise in -1e-6..1e-6f64,
        ) {
            // rotations a hair off (as a quantized network gives): forward_clamped lands close
            let p = target_in(&robot, u, v, w);
            let mut theta = robot.inverse(p).unwrap();
            theta.0[0] += noise;
            let (q, _) = robot.forward_clamped(theta);
            let gap = robot.reach()[2].1 - p.z;
            prop_assume!(gap > 1e-3);
            // Changing L1 by δ = r·noise moves y by L1·δ/D' (D' the reduced depth; x needs
            // only L2, L3) and z by (L1·δ + y'·L1·δ/D')/(H' − z): first-order, doubled.
            let [(_, _), (y0, y1), (_, _)] = robot.reach();
            let depth = y1 - y0;
            let l1 = robot.cable_lengths(p).unwrap().0[0];
            let delta = robot.drum_radius() * noise.abs();
            let dy = l1 * delta / depth;
            let dz = (l1 * delta + (p.y - y0) * dy) / gap;
            let f = robot.frame();
            let scale = f.breadth.max(f.depth).max(f.height);
            let bound = 2.0 * (dy + dz) + 1e-9 * scale;
            prop_assert!(q.distance(&p) <= bound, "{:?} vs {:?} (bound {})", q, p, bound);
        }
    }
}
