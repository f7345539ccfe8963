//! Arbitrary bytes as the UART stream of the firmware: `protocol::serve_bytes` with the real
//! `MicroSolver` on a fixture model and a host `Platform`.
//!
//! The first byte picks the model (float32 / int8 weights / int8 in and out) and how the
//! platform behaves (instruction counter absent, present, or present and saturated); the rest
//! is the stream. Besides "no panic", the answers are checked against an
//! independent split of the stream into lines: exactly one answer line per non-blank line,
//! `error: ...` exactly for the lines `parse_request` refuses or that are too long, and a
//! solve answer is four finite `f32` values.
#![no_main]

use std::fmt::Write;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use tflite_rs::micro::{Interpreter, Model};
use tflite_rs::protocol::{
    parse_request, serve_bytes, MemoryReport, MicroSolver, Platform, Request, Service, MAX_LINE,
};

static MODELS: [&[u8]; 3] = [
    include_bytes!("../../fixtures/models/official/kinematics_float32.tflite"),
    include_bytes!("../../fixtures/models/official/kinematics_int8_weights.tflite"),
    include_bytes!("../../fixtures/models/official/kinematics_int8_io.tflite"),
];

fn models() -> &'static [Model<'static>] {
    static LOADED: OnceLock<Vec<Model<'static>>> = OnceLock::new();
    LOADED.get_or_init(|| {
        MODELS
            .iter()
            .map(|b| Model::from_bytes(b).expect("fixture model loads"))
            .collect()
    })
}

/// Most inferences (model or analytic IK) one input may ask `bench` to run for real.
const RUN_BUDGET: u64 = 2_000;

/// How the host platform answers the instruction counter.
#[derive(Clone, Copy, PartialEq)]
enum Counter {
    Absent,
    Runs,
    /// Counts `u64::MAX` instructions for any work.
    Saturates,
}

struct Host {
    counter: Counter,
}

impl Platform for Host {
    fn name(&self) -> &'static str {
        "fuzz"
    }
    fn count_start(&mut self) -> Option<u32> {
        (self.counter != Counter::Absent).then_some(0)
    }
    fn count_since(&mut self, _: u32) -> u64 {
        match self.counter {
            Counter::Absent => 0,
            Counter::Runs => 1_000,
            Counter::Saturates => u64::MAX,
        }
    }
    fn stack_mark(&mut self) -> Option<u32> {
        (self.counter != Counter::Absent).then_some(0)
    }
    fn stack_since(&mut self, _: u32) -> u32 {
        512
    }
    fn memory(&mut self) -> MemoryReport {
        MemoryReport {
            flash: 1,
            ram_static: u32::MAX,
            stack_peak: u32::MAX,
            stack_start_up: u32::MAX,
            stack_serving: u32::MAX,
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, stream)) = data.split_first() else {
        return;
    };
    let model = &models()[usize::from(mode & 3) % MODELS.len()];

    // The independent view of the stream: lines end at ';' or '\n'; a trailing partial line
    // is still buffered and gets no answer.
    let mut expected: Vec<Option<Request>> = Vec::new(); // None: an error answer is due
    let mut segments: Vec<&[u8]> = stream.split(|&b| b == b';' || b == b'\n').collect();
    segments.pop();
    for seg in segments {
        if seg.len() > MAX_LINE {
            expected.push(None);
            continue;
        }
        match parse_request(seg) {
            Ok(None) => {}
            Ok(Some(r)) => expected.push(Some(r)),
            Err(_) => expected.push(None),
        }
    }

    let mut counter = match (mode >> 2) % 3 {
        0 => Counter::Absent,
        1 => Counter::Runs,
        _ => Counter::Saturates,
    };
    // `bench N` / `bench ik N` with a counter does N real calls (N up to MAX_BENCH_RUNS, as
    // the board allows): over a budget the platform has no counter instead, so one valid but
    // long input cannot take the whole run (a 10 s timeout found `bench 86200`,
    // fuzz/seeds/protocol_line/timeout-bench-86200). The answers are checked the same way
    // either way.
    let runs: u64 = expected
        .iter()
        .map(|r| match r {
            Some(Request::Bench { runs } | Request::BenchIk { runs }) => u64::from(*runs),
            _ => 0,
        })
        .sum();
    if runs > RUN_BUDGET {
        counter = Counter::Absent;
    }

    let mut arena = vec![0u8; model.arena_size()];
    let interp = Interpreter::new(model, &mut arena).expect("arena_size() suffices");
    let solver = MicroSolver::new(interp, "fuzz").expect("a 6-in 4-out fixture");
    let mut service = Service::new(solver);
    let mut out = String::new();
    serve_bytes(&mut service, stream, &mut Host { counter }, &mut out).expect("String never fails");
    assert!(
        out.is_empty() || out.ends_with('\n'),
        "unterminated answer {out:?}"
    );
    let answers: Vec<&str> = out.lines().collect();
    assert_eq!(
        answers.len(),
        expected.len(),
        "one answer per line: {out:?}"
    );
    for (answer, request) in answers.iter().zip(&expected) {
        match request {
            None => assert!(answer.starts_with("error: "), "{answer:?}"),
            Some(Request::Solve(_)) => {
                if answer.starts_with("error: model") {
                    continue;
                }
                let v: Vec<f32> = answer
                    .split(',')
                    .map(|w| w.parse().expect("a solve answer is numbers"))
                    .collect();
                assert_eq!(v.len(), 4, "{answer:?}");
                assert!(v.iter().all(|x| x.is_finite()), "{answer:?}");
            }
            Some(Request::Info) => assert!(answer.starts_with("info board=fuzz "), "{answer:?}"),
            Some(Request::Bench { runs }) => {
                let mut want = String::new();
                let _ = write!(want, "bench n={runs} ");
                assert!(
                    answer.starts_with(&want) || answer.starts_with("error: "),
                    "{answer:?}"
                );
                assert_eq!(answer.starts_with("error: "), counter == Counter::Absent);
            }
            Some(Request::BenchIk { runs }) => {
                let mut want = String::new();
                let _ = write!(want, "bench ik n={runs} ");
                assert!(
                    answer.starts_with(&want) || answer.starts_with("error: "),
                    "{answer:?}"
                );
                assert_eq!(answer.starts_with("error: "), counter == Counter::Absent);
            }
        }
    }
});
