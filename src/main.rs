//! The `floatdrop` binary: a thin command line over the library.

use clap::{Parser, Subcommand};
use floatdrop::config::Problem;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

/// print!/println! that ignore a closed stdout (`floatdrop … | head`).
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}
macro_rules! sayln {
    ($($t:tt)*) => {{
        use std::io::Write;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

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
    /// A phase diagram: one evaporation path per grid point, in parallel,
    /// resumable, shardable (see README, "Sweeps").
    Sweep {
        /// Sweep definition (TOML); not needed with --preset or --merge.
        sweep: Option<PathBuf>,
        /// Output directory (points/, table.csv, figures).
        #[arg(long)]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Run only the K-th of N disjoint subsets of the points (K/N, 1 ≤ K ≤ N).
        #[arg(long)]
        shard: Option<String>,
        /// A built-in diagram of SPEC §6: paper-a, paper-b or paper-c.
        #[arg(long)]
        preset: Option<String>,
        /// Only assemble table.csv and the figures from the points in --out.
        #[arg(long)]
        merge: bool,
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
                say!("{}", floatdrop::run::table(summary));
                sayln!("wrote {}", out.join("summary.json").display());
            }
            result?;
            Ok(())
        }
        Command::Sweep { sweep, out, jobs, shard, preset, merge } => run_sweep(sweep, out, jobs, shard, preset, merge),
        Command::Bench { quick } => {
            floatdrop::bench::run(&mut std::io::stdout().lock(), quick)?;
            Ok(())
        }
    }
}

fn parse_shard(text: &str) -> anyhow::Result<(usize, usize)> {
    let bad = || anyhow::anyhow!("--shard {text}: must be K/N with 1 ≤ K ≤ N, e.g. 2/8");
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if k == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

fn run_sweep(
    file: Option<PathBuf>,
    out: PathBuf,
    jobs: Option<usize>,
    shard: Option<String>,
    preset: Option<String>,
    merge: bool,
) -> anyhow::Result<()> {
    use floatdrop::sweep::{self, spec::Sweep};
    let given =
        match (&file, &preset) {
            (Some(_), Some(_)) => anyhow::bail!("give either a sweep file or --preset, not both"),
            (Some(path), None) => Some(Sweep::from_file(path)?),
            (None, Some(name)) => Some(Sweep::preset(name).ok_or_else(|| {
                anyhow::anyhow!("--preset {name}: unknown; the presets are paper-a, paper-b, paper-c")
            })?),
            (None, None) => None,
        };
    if jobs == Some(0) {
        anyhow::bail!("--jobs 0: must be at least 1");
    }
    let def = match (given, merge) {
        (Some(s), _) => s,
        (None, true) => sweep::load_from(&out)?,
        (None, false) => anyhow::bail!("no sweep: give SWEEP.toml or --preset (or --merge DIR to assemble)"),
    };
    let shard = shard.as_deref().map(parse_shard).transpose()?;
    if !merge {
        let opts = sweep::RunOptions { jobs, shard, progress: std::io::stderr().is_terminal() };
        let r = sweep::run(&def, &out, &opts)?;
        sayln!(
            "{} points{}: {} computed ({} not complete) in {:.2} s, {} already done",
            r.points,
            shard.map_or(String::new(), |(k, n)| format!(" in shard {k}/{n}")),
            r.computed,
            r.failed,
            r.seconds,
            r.skipped
        );
        if let Some((_, n)) = shard {
            sayln!("when all {n} shards are done: floatdrop sweep --merge --out {}", out.display());
            return Ok(());
        }
    } else {
        def.claim(&out)?;
    }
    let figures = def.config.get("output").and_then(|o| o.get("figures")).and_then(|f| f.as_bool()).unwrap_or(true);
    let asm = sweep::assemble(&def, &out, figures)?;
    if asm.missing > 0 {
        eprintln!("warning: {} of {} points have no result yet", asm.missing, asm.present + asm.missing);
    }
    let files: Vec<String> = asm.files.iter().map(|f| out.join(f).display().to_string()).collect();
    sayln!("wrote {}", files.join(", "));
    Ok(())
}
