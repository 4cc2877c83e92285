//! The `floatdrop` binary: a thin command line over the library.

use clap::{Parser, Subcommand};
use floatdrop::config::Problem;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "floatdrop",
    version,
    about = "Shapes of bare and encapsulated droplets floating at an oil–air interface"
)]
struct Cli {
    /// Log every continuation step to stderr.
    #[arg(long, global = true)]
    verbose: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Reference state, then the evaporation path (no CONFIG: the worked example of SPEC §6).
    Solve {
        /// Configuration file (TOML).
        config: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Timings of the standard problems.
    Bench {
        /// Fewer repetitions, smaller problems.
        #[arg(long)]
        quick: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    floatdrop::solver::continuation::set_verbose(cli.verbose);
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error on one line (library errors already name their causes).
fn one_line(e: &anyhow::Error) -> String {
    e.to_string()
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Solve { config, out } => {
            let problem = match &config {
                Some(path) => Problem::from_file(path)?,
                None => Problem::worked_example(),
            };
            let progress = std::io::stderr().is_terminal();
            let result = floatdrop::run::solve(&problem, &out, progress);
            if let Ok(summary) = &result {
                print!("{}", floatdrop::run::table(summary));
                println!("wrote {}", out.join("summary.json").display());
            }
            result?;
            Ok(())
        }
        Command::Bench { quick } => {
            floatdrop::bench::run(&mut std::io::stdout().lock(), quick)?;
            Ok(())
        }
    }
}
