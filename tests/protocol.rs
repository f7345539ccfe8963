//! The UART line protocol on the host: parsing, answers, errors, `info`/`bench`, and hostile
//! byte streams (no panic, every line answered once, the service keeps serving).
//!
//! The solver here is the analytic inverse kinematics (an independent truth for what the
//! protocol should print); `tests/firmware_qemu.rs` runs the same protocol with the model.

use std::fmt::{self, Write};

use tflite_rs::kinematics::{Frame, Position, Robot, PAPER_DRUM_RADIUS};
use tflite_rs::protocol::{
    parse_request, serve_bytes, Line, LineBuffer, MemoryReport, Platform, ProtocolError, Request,
    Service, SolveError, Solver, MAX_BENCH_RUNS, MAX_LINE,
};

/// The analytic IK, rounded to f32, as a protocol solver.
struct Analytic {
    calls: u64,
}

impl Solver for Analytic {
    fn solve_into(&mut self, f: &[f32; 6], answer: &mut [f32; 4]) -> Result<(), SolveError> {
        self.calls += 1;
        let frame = Frame::new(f[3].into(), f[4].into(), f[5].into())
            .map_err(|_| SolveError::Interpreter)?;
        let robot = Robot::point(frame, PAPER_DRUM_RADIUS).map_err(|_| SolveError::Interpreter)?;
        let t = robot
            .inverse(Position {
                x: f[0].into(),
                y: f[1].into(),
                z: f[2].into(),
            })
            .map_err(|_| SolveError::Interpreter)?;
        *answer = t.0.map(|v| v as f32);
        Ok(())
    }

    fn describe(&self, out: &mut dyn Write) -> fmt::Result {
        out.write_str("model=analytic")
    }
}

/// A solver whose output is NaN: the protocol must refuse to print it.
struct Broken;

impl Solver for Broken {
    fn solve_into(&mut self, _: &[f32; 6], answer: &mut [f32; 4]) -> Result<(), SolveError> {
        *answer = [1.0, f32::NAN, 0.0, 0.0];
        Ok(())
    }
    fn describe(&self, out: &mut dyn Write) -> fmt::Result {
        out.write_str("model=broken")
    }
}

/// A board whose "instruction counter" counts calls of the work closure's inner loop body
/// through the solver: it charges `per_run` for every solver call made during the measurement.
struct FakeBoard {
    counter: bool,
    stack_probes: u32,
}

impl Platform for FakeBoard {
    fn name(&self) -> &'static str {
        "host-test"
    }
    fn count_start(&mut self) -> Option<u32> {
        // Time by solver calls: the loop-only closure makes none, so the per-inference figure
        // must come out as exactly COST_PER_CALL.
        self.counter.then(|| CALLS.with(|c| c.get()) as u32)
    }
    fn count_since(&mut self, start: u32) -> u64 {
        let calls = CALLS.with(|c| c.get()) - u64::from(start);
        calls * COST_PER_CALL + 17
    }
    fn stack_mark(&mut self) -> Option<u32> {
        self.stack_probes += 1;
        Some(0)
    }
    fn stack_since(&mut self, _: u32) -> u32 {
        640
    }
    fn memory(&mut self) -> MemoryReport {
        MemoryReport {
            flash: 30_000,
            ram_static: 4_000,
            stack_peak: 1_200,
            stack_start_up: 1_200,
            stack_serving: 900,
        }
    }
}

const COST_PER_CALL: u64 = 1234;

thread_local! {
    static CALLS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// The analytic solver, counting its calls for `FakeBoard`.
struct Counted(Analytic);

impl Solver for Counted {
    fn solve_into(&mut self, f: &[f32; 6], answer: &mut [f32; 4]) -> Result<(), SolveError> {
        CALLS.with(|c| c.set(c.get() + 1));
        self.0.solve_into(f, answer)
    }
    fn describe(&self, out: &mut dyn Write) -> fmt::Result {
        self.0.describe(out)
    }
}

fn run(input: &str) -> String {
    let mut service = Service::new(Counted(Analytic { calls: 0 }));
    let mut board = FakeBoard {
        counter: true,
        stack_probes: 0,
    };
    let mut out = String::new();
    serve_bytes(&mut service, input.as_bytes(), &mut board, &mut out).unwrap();
    out
}

#[test]
fn target_lines_give_the_analytic_rotations_as_shortest_round_trip_f32() {
    let out = run("1,1,1,3,3,3;\n0.5,2,0.5,1.5,4,2\n");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 2, "{out}");
    for (line, target) in lines.iter().zip([
        [1.0f64, 1.0, 1.0, 3.0, 3.0, 3.0],
        [0.5, 2.0, 0.5, 1.5, 4.0, 2.0],
    ]) {
        let robot = Robot::point(
            Frame::new(target[3], target[4], target[5]).unwrap(),
            PAPER_DRUM_RADIUS,
        )
        .unwrap();
        let expected = robot
            .inverse(Position {
                x: target[0],
                y: target[1],
                z: target[2],
            })
            .unwrap();
        let got: Vec<f32> = line.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(got.len(), 4);
        for (g, e) in got.iter().zip(expected.0) {
            // Shortest round trip: the printed text parses back to exactly the f32.
            assert_eq!(*g, e as f32, "{line}");
        }
        assert_eq!(
            *line,
            format!(
                "{},{},{},{}",
                expected.0[0] as f32,
                expected.0[1] as f32,
                expected.0[2] as f32,
                expected.0[3] as f32
            )
        );
    }
}

#[test]
fn terminators_blanks_and_carriage_returns() {
    // `;` then `\n` makes an empty second line, which gets no answer; CRLF works; blanks around
    // fields are ignored.
    let a = run("1,1,1,3,3,3;\n");
    let b = run(" 1 , 1,1 ,3,3,3 \r\n");
    let c = run("1,1,1,3,3,3\n\n\n;;");
    assert_eq!(a.lines().count(), 1);
    assert_eq!(a, b);
    assert_eq!(a, c);
}

#[test]
fn bad_lines_get_errors_and_the_service_keeps_serving() {
    let long = "1".repeat(MAX_LINE + 1);
    let input = format!(
        "1,2,3\n1,2,z,4,5,6\n1,2,3,4,5,6,7\nnan,1,1,3,3,3\n1,1,1e39,3,3,3\n4,1,1,3,3,3\n\
         1,1,1,0,3,3\n1,1,1,-3,3,3\n{long}\nhello\nbench\nbench 0\nbench {}\nbench x\ninfo extra\n\
         1,1,1,3,3,3\n",
        MAX_BENCH_RUNS + 1
    );
    let out = run(&input);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 16, "{out}");
    for line in &lines[..15] {
        assert!(line.starts_with("error: "), "{line}");
    }
    assert!(
        !lines[15].starts_with("error"),
        "the service stopped serving: {out}"
    );
    insta::assert_snapshot!("bad_lines", out);
}

#[test]
fn non_ascii_bytes_are_refused_with_their_column() {
    let mut service = Service::new(Analytic { calls: 0 });
    let mut board = FakeBoard {
        counter: false,
        stack_probes: 0,
    };
    let mut out = String::new();
    serve_bytes(
        &mut service,
        b"1,1,\xff,3,3,3\n\x00\n",
        &mut board,
        &mut out,
    )
    .unwrap();
    assert_eq!(
        out,
        "error: byte 0xff at column 5 is not printable ASCII\n\
         error: byte 0x00 at column 1 is not printable ASCII\n"
    );
}

#[test]
fn over_long_lines_are_dropped_whole() {
    let mut lines = LineBuffer::new();
    for _ in 0..MAX_LINE {
        assert_eq!(lines.push(b'1'), None);
    }
    assert_eq!(lines.push(b'\n'), Some(Line::Text(&[b'1'; MAX_LINE][..])));
    for _ in 0..MAX_LINE + 5 {
        assert_eq!(lines.push(b'2'), None);
    }
    assert_eq!(
        lines.push(b';'),
        Some(Line::TooLong {
            length: MAX_LINE + 5
        })
    );
    // The buffer is clean afterwards.
    for &b in b"info" {
        lines.push(b);
    }
    assert_eq!(lines.push(b'\n'), Some(Line::Text(b"info")));
}

#[test]
fn requests_parse() {
    assert_eq!(parse_request(b"  info "), Ok(Some(Request::Info)));
    assert_eq!(
        parse_request(b"bench 1000"),
        Ok(Some(Request::Bench { runs: 1000 }))
    );
    assert_eq!(
        parse_request(b"bench ik 7"),
        Ok(Some(Request::BenchIk { runs: 7 }))
    );
    assert_eq!(parse_request(b"   \r"), Ok(None));
    assert_eq!(
        parse_request(b"1,2"),
        Err(ProtocolError::FieldCount { found: 2 })
    );
    assert_eq!(
        parse_request(b"1,1,1,3,3,"),
        Err(ProtocolError::NotANumber { field: 5 })
    );
    assert_eq!(
        parse_request(b"1,1,inf,3,3,3"),
        Err(ProtocolError::NonFinite { field: 2 })
    );
    match parse_request(b"1,1,1,3,3,3") {
        Ok(Some(Request::Solve(t))) => assert_eq!(t.features, [1.0, 1.0, 1.0, 3.0, 3.0, 3.0]),
        other => panic!("{other:?}"),
    }
    // The frame's edges are reachable (the data set has x = 0).
    assert!(matches!(
        parse_request(b"0,0,0,1,1,1"),
        Ok(Some(Request::Solve(_)))
    ));
    assert!(matches!(
        parse_request(b"1.5,0,0,1,1,1"),
        Err(ProtocolError::Target(_))
    ));
}

#[test]
fn info_and_bench() {
    let out = run("info\nbench 10\nbench ik 10\ninfo\n");
    insta::assert_snapshot!("info_and_bench", out);
    let lines: Vec<&str> = out.lines().collect();
    // The fake counter charges COST_PER_CALL per solver call plus a constant per measurement,
    // which the loop-overhead subtraction must cancel exactly.
    assert_eq!(
        lines[1],
        format!("bench n=10 instructions_per_inference={COST_PER_CALL}")
    );
}

#[test]
fn a_board_without_instruction_counter_says_so() {
    let mut service = Service::new(Analytic { calls: 0 });
    let mut board = FakeBoard {
        counter: false,
        stack_probes: 0,
    };
    let mut out = String::new();
    serve_bytes(&mut service, b"bench 5\nbench ik 5\n", &mut board, &mut out).unwrap();
    assert_eq!(
        out,
        "error: bench: this board has no instruction counter\n\
         error: bench: this board has no instruction counter\n"
    );
    // The stack was still measured on one inference.
    assert_eq!(board.stack_probes, 1);
}

#[test]
fn a_non_finite_model_output_is_an_error_not_a_number() {
    let mut service = Service::new(Broken);
    let mut board = FakeBoard {
        counter: false,
        stack_probes: 0,
    };
    let mut out = String::new();
    serve_bytes(&mut service, b"1,1,1,3,3,3\n", &mut board, &mut out).unwrap();
    assert_eq!(out, "error: model: output t1 is not finite\n");
}

/// xorshift64*: a seeded, dependency-free byte source for the fuzz loop below.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
}

#[test]
fn hostile_byte_streams_never_panic_and_every_line_is_answered_at_most_once() {
    let alphabet = b"0123456789.,;\n-+eEinfaNbh \r\t\xff\x00";
    let mut rng = Rng(0x5eed_1234_dead_beef);
    let mut board = FakeBoard {
        counter: true,
        stack_probes: 0,
    };
    for round in 0..3000 {
        let len = (rng.next() % 400) as usize;
        let bytes: Vec<u8> = (0..len)
            .map(|_| {
                let r = rng.next();
                if r.is_multiple_of(7) {
                    (r >> 8) as u8
                } else {
                    alphabet[(r >> 8) as usize % alphabet.len()]
                }
            })
            .collect();
        let mut service = Service::new(Analytic { calls: 0 });
        let mut out = String::new();
        serve_bytes(&mut service, &bytes, &mut board, &mut out).unwrap();
        let terminators = bytes.iter().filter(|&&b| b == b';' || b == b'\n').count();
        assert!(
            out.lines().count() <= terminators,
            "round {round}: more answers than lines"
        );
        // Then a good line still gets a good answer.
        let mut tail = String::new();
        serve_bytes(&mut service, b"\n1,1,1,3,3,3\n", &mut board, &mut tail).unwrap();
        assert_eq!(
            tail.lines().last(),
            run("1,1,1,3,3,3\n").lines().last(),
            "round {round}: {bytes:?}"
        );
    }
}

fn same(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

#[test]
fn parse_f32_matches_core_bit_for_bit() {
    use tflite_rs::protocol::{parse_f32, NumberError};
    let fixed = [
        "0",
        "-0",
        "+0.0",
        "1",
        "0.1",
        ".5",
        "5.",
        "1e10",
        "1E-10",
        "3.4028235e38",
        "3.4028236e38",
        "3.5e38",
        "1e39",
        "1.1754944e-38",
        "1.17549435e-38",
        "1e-45",
        "1.4e-45",
        "7e-46",
        "7.1e-46",
        "1e-46",
        "2.8e-45",
        "16777217",
        "16777219",
        "33554433",
        "0.000000000000001",
        "123456789012345678",
        "1234567890123456789",
        "9999999999999999999e-20",
        "1e-60",
        "00000.000001",
        "4.2e+1",
        "inf",
        "-Infinity",
        "NaN",
        "340282356779733661637539395458142568447",
        "1e38",
        "5e-324",
    ];
    for s in fixed {
        let ours = parse_f32(s);
        let core: f32 = s.parse().unwrap();
        match ours {
            Ok(v) => assert!(same(v, core), "{s}: {v:e} vs core {core:e}"),
            Err(NumberError::TooManyDigits) => assert!(s.len() > 19, "{s}"),
            Err(e) => panic!("{s}: {e:?}"),
        }
    }
    for bad in [
        "", "-", ".", "e5", "1e", "1e+", "1.2.3", "1,2", "0x10", "1 2", "++1", "1e5.0",
    ] {
        assert_eq!(parse_f32(bad), Err(NumberError::Syntax), "{bad:?}");
        assert!(bad.parse::<f32>().is_err() || bad.is_empty(), "{bad:?}");
    }
    assert_eq!(
        parse_f32("12345678901234567891"),
        Err(NumberError::TooManyDigits)
    );
    // Trailing and leading zeros do not count.
    assert!(parse_f32("0.000000000000000000000000012345000000000000000000000").is_ok());

    let mut rng = Rng(0x0dd_ba11_cafe_f00d);
    for _ in 0..200_000 {
        let r = rng.next();
        let s = match r % 4 {
            // Random f32 values, printed shortest (round trip) and in exponent form.
            0 => {
                let v = f32::from_bits(rng.next() as u32);
                if !v.is_finite() {
                    continue;
                }
                if r & 16 == 0 {
                    format!("{v}")
                } else {
                    format!("{v:e}")
                }
            }
            // Random f64 values: 17-digit decimals near f32 rounding boundaries.
            1 => {
                let v = f64::from_bits(rng.next() >> 2) * if r & 8 == 0 { 1.0 } else { 1e-300 };
                if !v.is_finite() || v.abs() > 1e40 || format!("{v:e}").len() > 26 {
                    continue;
                }
                format!("{v:e}")
            }
            // Random digit strings with a random point and exponent.
            _ => {
                let n = 1 + (rng.next() % 19) as usize;
                let mut digits: Vec<u8> = (0..n).map(|_| b'0' + (rng.next() % 10) as u8).collect();
                let point = (rng.next() % (n as u64 + 1)) as usize;
                digits.insert(point, b'.');
                let e = (rng.next() % 120) as i64 - 60;
                format!("{}e{e}", String::from_utf8(digits).unwrap())
            }
        };
        let core: f32 = s.parse().unwrap();
        match parse_f32(&s) {
            Ok(v) => assert!(same(v, core), "{s}: {v:e} vs core {core:e}"),
            Err(NumberError::TooManyDigits) => {}
            Err(e) => panic!("{s}: {e:?}"),
        }
    }
}

/// `ShortestF32` against core's `{}` on every kind of `f32`: each binade's first and last
/// thousands of significands (powers of two, where the interval is lopsided, and their
/// neighbours), all subnormals near the bottom, integers around 2^24, decimal-looking values
/// and a million random bit patterns. The firmware's answers are these strings, so they must be
/// core's byte for byte.
#[test]
fn shortest_f32_matches_core_display() {
    use tflite_rs::protocol::ShortestF32;
    let check = |v: f32| {
        let (ours, core) = (ShortestF32(v).to_string(), v.to_string());
        assert_eq!(ours, core, "bits {:#010x}", v.to_bits());
    };
    for v in [
        0.0f32,
        -0.0,
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MIN_POSITIVE,
        f32::MAX,
        f32::MIN,
        f32::EPSILON,
        1e-45,
        0.1,
        0.3,
        1.0 / 3.0,
        123456.79,
        16777216.0,
        16777217.0,
        1e30,
        9.999999e-5,
    ] {
        check(v);
    }
    for biased in 0..255u32 {
        for fraction in (0..2000u32).chain((1 << 23) - 2000..1 << 23) {
            let bits = biased << 23 | fraction;
            check(f32::from_bits(bits));
            check(-f32::from_bits(bits));
        }
    }
    for n in 0..200_000u32 {
        check(n as f32 * 0.001);
        check(f32::from_bits(n));
        check(16_700_000.0 + n as f32);
    }
    let mut rng = Rng(0x5eed_f10a_7000_0001);
    for _ in 0..1_000_000 {
        check(f32::from_bits(rng.next() as u32));
    }
}

/// `write_u64` (the firmware's integers: counts, bytes, instructions) against core's `{}`:
/// every power of ten and its neighbours (where the nine-digit groups split and zero-pad),
/// the extremes and a million random values of every length.
#[test]
fn write_u64_matches_core_display() {
    use tflite_rs::protocol::write_u64;
    let check = |v: u64| {
        let mut ours = String::new();
        write_u64(&mut ours, v).unwrap();
        assert_eq!(ours, v.to_string());
    };
    let mut p = 1u64;
    loop {
        for v in [p - 1, p, p + 1, p.wrapping_mul(9)] {
            check(v);
        }
        match p.checked_mul(10) {
            Some(next) => p = next,
            None => break,
        }
    }
    for v in [
        0,
        u64::MAX,
        u64::MAX - 1,
        u32::MAX.into(),
        1 << 32,
        1_000_000_000_000_000_001,
    ] {
        check(v);
    }
    let mut rng = Rng(0x5eed_0064_0000_0002);
    for _ in 0..1_000_000 {
        let v = rng.next();
        check(v >> (v % 64));
    }
}

/// The protocol's own `f32` frame-and-target check (which keeps `f64` arithmetic out of the
/// firmware) gives exactly the analytic kinematics' verdict and error, in `f64`, on targets
/// inside, on the edge of and outside frames, and on invalid frames.
#[test]
fn the_f32_target_check_agrees_with_the_analytic_kinematics() {
    use tflite_rs::protocol::{check_target_analytic, parse_target, ShortestF32, Target};
    let mut rng = Rng(0x07a5_6e7c_0ffe_e011);
    let pick = |rng: &mut Rng| -> f32 {
        match rng.next() % 8 {
            0 => 0.0,
            1 => -0.0,
            2 => -((rng.next() % 1000) as f32) / 100.0,
            3 => f32::from_bits(rng.next() as u32 & 0x7f7f_ffff),
            4 => 3.0,
            _ => (rng.next() % 1000) as f32 / 100.0,
        }
    };
    let (mut accepted, mut refused) = (0, 0);
    for _ in 0..100_000 {
        let mut features = [0f32; 6];
        for f in features.iter_mut() {
            *f = pick(&mut rng);
        }
        if rng.next().is_multiple_of(2) {
            // A target exactly on a face of its frame.
            let axis = (rng.next() % 3) as usize;
            features[axis] = features[axis + 3];
        }
        let text = features.map(|v| ShortestF32(v).to_string()).join(",");
        let ours = parse_target(&text).map(|t| t.features);
        let analytic = check_target_analytic(&Target { features }).map(|()| features);
        assert_eq!(ours, analytic, "{text}");
        if ours.is_ok() {
            accepted += 1;
        } else {
            refused += 1;
        }
    }
    assert!(
        accepted > 1_000 && refused > 1_000,
        "{accepted} / {refused}"
    );
}

/// A service built in place (the firmware's start-up, `Service::init*` into a static) answers
/// byte for byte as one built by value, `bench ik` included or refused alike.
#[test]
fn a_service_built_in_place_answers_as_one_built_by_value() {
    let requests: &[u8] = b"1,1,1,3,3,3\n0.5,2,0.5,1.5,4,2;bench 3\nbench ik 2\nnope\n";
    let serve = |service: &mut Service<Analytic>| {
        let mut board = FakeBoard {
            counter: true,
            stack_probes: 0,
        };
        let mut out = String::new();
        serve_bytes(service, requests, &mut board, &mut out).unwrap();
        out
    };
    let solver = || Analytic { calls: 0 };
    let mut slot = Box::new(std::mem::MaybeUninit::uninit());
    let with_ik = serve(Service::init(&mut slot, solver()));
    assert_eq!(with_ik, serve(&mut Service::new(solver())));
    assert!(with_ik.contains("bench ik n=2 "), "{with_ik}");
    let mut slot = Box::new(std::mem::MaybeUninit::uninit());
    let without = serve(Service::init_without_ik_bench(&mut slot, solver()));
    assert_eq!(without, serve(&mut Service::without_ik_bench(solver())));
    assert_ne!(without, with_ik);
    assert_eq!(without.lines().count(), with_ik.lines().count());
}
