//! Subcommands. Each module parses its own arguments and calls the library; errors are
//! printed once, as `error: ...`, without a backtrace.

use clap::{Parser, Subcommand};

mod convert;
mod dataset;
mod eval;
mod import;
mod inspect;
mod pipeline;
mod run;
mod train;

/// What every subcommand returns; the message is printed as `error: <message>`.
pub type CliResult = Result<(), Box<dyn std::error::Error>>;

#[derive(Parser)]
#[command(
    name = "tflite-rs",
    version,
    about = "From training to a microcontroller: kinematics data, MLP training, TFLite conversion and a micro-interpreter"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate the kinematics data set (the authors' grid by default) as CSV.
    Dataset(dataset::Args),
    /// Train the MLP on a kinematics CSV and write model.json.
    Train(train::Args),
    /// Convert a model.json to a .tflite FlatBuffer.
    Convert(convert::Args),
    /// Import a Keras model (.keras or .h5) as model.json.
    Import(import::Args),
    /// Describe a .tflite file: ops, tensors, sizes and the arena it needs.
    Inspect(inspect::Args),
    /// Run a .tflite file through the micro-interpreter on CSV rows.
    Run(run::Args),
    /// Evaluate a model.json or .tflite against kinematics data.
    Eval(eval::Args),
    /// The whole job: data, training, conversion in every mode, evaluation, report.
    Pipeline(pipeline::Args),
}

/// Parses the command line, runs the subcommand and returns the process exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Dataset(a) => dataset::run(a),
        Command::Train(a) => train::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Import(a) => import::run(a),
        Command::Inspect(a) => inspect::run(a),
        Command::Run(a) => run::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Pipeline(a) => pipeline::run(a),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            1
        }
    }
}
