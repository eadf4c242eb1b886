//! `petrinav`: the one launcher of the robot runtime.
//!
//! The binary is glue only. `gspn` subcommands call the `gspn` crate;
//! `bench` runs the benchmarks that compare petrinav with its peers. Every
//! error is printed as one message and exits with code 2.

mod cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// petrinav: dependable mobile-robot navigation with GSPN error recovery.
#[derive(Debug, Parser)]
#[command(name = "petrinav", version, about)]
struct Cli {
    /// Also write every trace event as JSON lines to this file.
    #[arg(long, global = true, value_name = "FILE")]
    log_json: Option<std::path::PathBuf>,
    /// Also write a Chrome trace (open it in ui.perfetto.dev) to this file.
    #[arg(long, global = true, value_name = "FILE")]
    chrome_trace: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Runs the whole stack (Fig. 3 with the GSPN ErrorRecoverer) on a
    /// scenario in the simulator.
    Run(cmd::run::RunArgs),
    /// Reproduces the paper's experiments: §5.1 pose uncertainty, §5.2 map
    /// update, §5.3 path blocking.
    Experiment(cmd::experiment::ExperimentArgs),
    /// The dependability evaluation: many randomized worlds, each under
    /// every recovery policy (gspn, the Nav2-style bt, none), paired.
    Eval(cmd::eval::EvalArgs),
    /// Filters a run's JSON-lines log, or prints the timeline of its GSPN
    /// firings and behaviour switches.
    Logs(cmd::logs::LogsArgs),
    /// Analyse, convert and simulate generalized stochastic Petri nets.
    Gspn {
        #[command(subcommand)]
        command: cmd::gspn::GspnCommand,
    },
    /// The simulated backend: the office map, and scenario runs.
    Sim {
        #[command(subcommand)]
        command: cmd::sim::SimCommand,
    },
    /// Benchmarks against the named peers, in one run.
    Bench {
        #[command(subcommand)]
        command: cmd::bench::BenchCommand,
    },
}

fn main() -> ExitCode {
    restore_sigpipe();
    let cli = Cli::parse();
    // A run keeps its log (and, asked, its trace) beside its other outputs.
    // They are written under a temporary name and renamed when the run is
    // over, so that a run that fails (a bad config) does not wipe the log
    // of the run before it: its own is kept as `*.failed`.
    let (mut json_file, mut chrome_file) = (cli.log_json.clone(), cli.chrome_trace.clone());
    let mut outputs: Vec<(std::path::PathBuf, std::path::PathBuf)> = Vec::new();
    if let Command::Run(a) = &cli.command {
        if let Err(e) = std::fs::create_dir_all(&a.out) {
            eprintln!("error: creating {}: {e}", a.out.display());
            return ExitCode::from(2);
        }
        let mut staged = |name: &str| {
            let (tmp, done) = (a.out.join(format!("{name}.tmp~")), a.out.join(name));
            outputs.push((tmp.clone(), done));
            Some(tmp)
        };
        if json_file.is_none() {
            json_file = staged("log.jsonl");
        }
        if a.trace && chrome_file.is_none() {
            chrome_file = staged("trace.json");
        }
    }
    // RUST_LOG filters; by default only warnings and errors reach stderr.
    // An eval's thousand runs would bury the console in their warnings:
    // only errors, unless RUST_LOG asks.
    let quiet = matches!(cli.command, Command::Eval(_));
    let telemetry = runtime::telemetry::init(&runtime::telemetry::TelemetryConfig {
        default_filter: if quiet { "error" } else { "warn" }.into(),
        file_filter: "info".into(),
        console: true,
        json_file,
        chrome_file,
    });
    let telemetry_guard = match telemetry {
        Ok(guard) => guard,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Run(args) => cmd::run::run(args),
        Command::Experiment(args) => cmd::experiment::run(args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Logs(args) => cmd::logs::run(args),
        Command::Gspn { command } => cmd::gspn::run(command),
        Command::Sim { command } => cmd::sim::run(command),
        Command::Bench { command } => cmd::bench::run(command),
    };
    // Flush and close the log files before they are renamed.
    drop(telemetry_guard);
    for (tmp, done) in outputs {
        let to = if result.is_ok() {
            done
        } else {
            done.with_extension(format!(
                "{}.failed",
                done.extension().and_then(|e| e.to_str()).unwrap_or("")
            ))
        };
        if let Err(e) = std::fs::rename(&tmp, &to) {
            eprintln!("error: renaming {} to {}: {e}", tmp.display(), to.display());
        }
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// A closed pipe (`petrinav gspn analyze net --json | head`) ends the
/// program quietly, as it does `cat` or `rg`, instead of a panic in
/// `println!`: Rust ignores SIGPIPE by default, so a write to a closed pipe
/// becomes an error that `println!` panics on.
fn restore_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first thing in `main`, before any thread exists, and
    // restores the signal's default disposition; no handler is installed.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
