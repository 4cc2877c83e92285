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
    /// A synthetic side-view image of a computed state (and IMAGE.json with what it shows).
    Render {
        /// Configuration file (TOML); none: the worked example.
        config: Option<PathBuf>,
        /// Output image (.png, or .jpg for JPEG artefacts).
        #[arg(long)]
        out: PathBuf,
        /// Pixels per unit length ℓ = V0^(1/3) (a [dimensional] input: ℓ mm; IMAGE.json and stdout give the mm per px).
        #[arg(long, default_value_t = 300.0, allow_negative_numbers = true, conflicts_with = "mm_per_px")]
        scale: f64,
        /// The camera's millimetres per pixel instead of --scale (a [dimensional] input).
        #[arg(long, allow_negative_numbers = true)]
        mm_per_px: Option<f64>,
        /// Image size WIDTHxHEIGHT in px.
        #[arg(long, default_value = "1280x1024")]
        size: String,
        /// Gaussian blur σ, px.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        blur: f64,
        /// Gaussian noise σ, grey levels.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        noise: f64,
        /// Noise seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Which state (one of the configuration's volume_ratios; default the last, or the reference).
        #[arg(long)]
        volume_ratio: Option<f64>,
    },
    /// Profiles and measures from side-view images (a sequence in parallel).
    Extract {
        /// Image files.
        #[arg(required = true)]
        images: Vec<PathBuf>,
        /// Millimetres per pixel.
        #[arg(long, allow_negative_numbers = true)]
        scale: f64,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// What cuts the silhouette.
        #[arg(long, value_enum, default_value = "floating")]
        geometry: floatdrop::sideview::extract::Geometry,
        /// Threshold as a fraction of the background (default: Otsu).
        #[arg(long)]
        threshold: Option<f64>,
        /// Row of the cut line in px (default: detected).
        #[arg(long)]
        cut_line: Option<f64>,
    },
    /// Parameter identification: fit the reference state to an extracted profile.
    Fit {
        /// Profile CSV from `extract` (of the reference state, Ṽ = 1).
        profile: PathBuf,
        /// Configuration (TOML): the start and the fixed values; a
        /// [dimensional] one is fitted at the profile's volume.
        #[arg(long)]
        config: PathBuf,
        /// Keys to fit, comma-separated: gamma1, gamma2, bond, density_ratio,
        /// wall_angle, or for a [dimensional] configuration
        /// tension_drop_air, tension_drop_oil, density_drop, wall_angle
        /// [default: gamma2,wall_angle or tension_drop_oil,wall_angle].
        #[arg(long)]
        free: Option<String>,
        /// Output directory (fit.json, fitted.toml, fit.svg/png).
        #[arg(long)]
        out: PathBuf,
        /// measures.csv of the sequence: fitted.toml's volume_ratios become its frames' V/V0.
        #[arg(long)]
        volumes: Option<PathBuf>,
        /// Fit the drop's outline only, not the oil surface beside it (the
        /// profile's meniscus points): where walls, the container's edge or
        /// a curved glass distort the surface line.
        #[arg(long)]
        outline_only: bool,
    },
    /// Measured profiles against the shapes predicted for their volumes
    /// (`solve` of a fit's fitted.toml): distances per profile, overlays.
    Compare {
        /// Profile CSVs from `extract`.
        #[arg(required = true)]
        profiles: Vec<PathBuf>,
        /// The fit's fit.json (its length unit ℓ).
        #[arg(long)]
        fit: PathBuf,
        /// The `solve` output directory of the prediction.
        #[arg(long)]
        predicted: PathBuf,
        /// Output directory (compare.csv, <name>.compare.svg/png).
        #[arg(long)]
        out: PathBuf,
    },
    /// Timings of the standard problems.
    Bench {
        /// Fewer repetitions, smaller problems.
        #[arg(long)]
        quick: bool,
        /// Draws of the contact path (its effort is chaotic: ranking two
        /// builds takes tens of draws, see docs/method.md).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u16).range(1..))]
        draws: u16,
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
        Command::Render { config, out, scale, mm_per_px, size, blur, noise, seed, volume_ratio } => {
            let problem = match &config {
                Some(path) => Problem::from_file(path)?,
                None => Problem::worked_example(),
            };
            let scale = match (mm_per_px, &problem.dimensional) {
                (None, _) => scale,
                (Some(mm), Some(d)) if mm > 0.0 && mm.is_finite() => d.scales().length_mm / mm,
                (Some(mm), Some(_)) => anyhow::bail!("--mm-per-px {mm}: must be a positive number"),
                (Some(_), None) => {
                    anyhow::bail!("--mm-per-px: needs a [dimensional] configuration (its lengths in mm); use --scale")
                }
            };
            let (width, height) = size
                .split_once('x')
                .and_then(|(a, b)| Some((a.parse::<u32>().ok()?, b.parse::<u32>().ok()?)))
                .filter(|(a, b)| (16..=16384).contains(a) && (16..=16384).contains(b))
                .ok_or_else(|| anyhow::anyhow!("--size {size}: must be WIDTHxHEIGHT in px, each 16 to 16384"))?;
            if !(scale > 0.0 && scale.is_finite()) {
                anyhow::bail!("--scale {scale}: must be a positive number of px per unit length");
            }
            for (flag, v) in [("--blur", blur), ("--noise", noise)] {
                if !(v >= 0.0 && v.is_finite()) {
                    anyhow::bail!("{flag} {v}: must be a non-negative number");
                }
            }
            let opts = floatdrop::sideview::render::RenderOptions {
                scale,
                width,
                height,
                blur,
                noise,
                seed,
                ..Default::default()
            };
            let (img, truth) = floatdrop::run::render(&problem, volume_ratio, &opts)?;
            let format = image::ImageFormat::from_path(&out)
                .map_err(|_| anyhow::anyhow!("{}: the extension must be .png or .jpg", out.display()))?;
            let mut bytes = Vec::new();
            img.write_to(&mut std::io::Cursor::new(&mut bytes), format)?;
            floatdrop::output::write_file(&out, &bytes)?;
            let mut json = serde_json::json!({ "render": opts, "truth": truth, "config": problem.source });
            // A [dimensional] input's image has a scale in mm: what
            // `extract --scale` takes.
            let mm_per_px = problem.dimensional.as_ref().map(|d| d.scales().length_mm / scale);
            if let Some(mm) = mm_per_px {
                json["mm_per_px"] = mm.into();
            }
            let side = out.with_extension("json");
            floatdrop::output::write_file(&side, serde_json::to_string_pretty(&json)?.as_bytes())?;
            sayln!("wrote {} and {}", out.display(), side.display());
            if let Some(mm) = mm_per_px {
                sayln!("scale {mm:.9} mm per px (extract --scale {mm:.9})");
            }
            Ok(())
        }
        Command::Extract { images, scale, out, geometry, threshold, cut_line } => {
            if !(scale > 0.0 && scale.is_finite()) {
                anyhow::bail!("--scale {scale}: must be a positive number of mm per px");
            }
            if threshold.is_some_and(|t| !(t > 0.0 && t < 1.0)) {
                anyhow::bail!("--threshold: must be a fraction of the background in (0, 1)");
            }
            let opts = floatdrop::sideview::extract::ExtractOptions { scale, geometry, threshold, cut_line };
            let results = floatdrop::sideview::extract_batch(&images, &opts, &out, std::io::stderr().is_terminal())?;
            let failed: Vec<&floatdrop::sideview::ImageResult> = results.iter().filter(|r| r.result.is_err()).collect();
            for r in &failed {
                eprintln!("{}: {}", r.path.display(), r.result.as_ref().err().unwrap());
            }
            for (r, ex) in results.iter().filter_map(|r| r.result.as_ref().ok().map(|ex| (r, ex))) {
                for w in &ex.warnings {
                    eprintln!("warning: {}: {w}", r.path.display());
                }
            }
            if results.len() > 1 {
                floatdrop::sideview::timeseries(&out.join("timeseries"), &results)?;
            }
            sayln!(
                "{} images: {} measured, {} failed; wrote {}",
                results.len(),
                results.len() - failed.len(),
                failed.len(),
                out.join("measures.csv").display()
            );
            if failed.len() == results.len() {
                anyhow::bail!(
                    "no image could be measured (reasons above and in {})",
                    out.join("measures.csv").display()
                );
            }
            Ok(())
        }
        Command::Fit { profile, config, free, out, volumes, outline_only } => {
            let file = config.display().to_string();
            let text = std::fs::read_to_string(&config).map_err(|e| anyhow::anyhow!("{file}: cannot read: {e}"))?;
            let mut problem = Problem::from_toml(&text, &file)?;
            let dimensional = problem.dimensional.is_some();
            let default = if dimensional { "tension_drop_oil,wall_angle" } else { "gamma2,wall_angle" };
            let free = floatdrop::fit::Free::parse_list(free.as_deref().unwrap_or(default), dimensional)
                .map_err(anyhow::Error::msg)?;
            let mut data = floatdrop::sideview::Profile::load(&profile).map_err(anyhow::Error::msg)?;
            if outline_only {
                data.meniscus.clear();
            }
            let pname = profile.display().to_string();
            // A [dimensional] input is fitted at the photo's volume: its
            // scale fixes ℓ, and with it Bo, R and h.
            let text = if dimensional {
                let (at_photo, given) =
                    floatdrop::fit::with_profile_volume(&text, &data).map_err(|e| anyhow::anyhow!("{pname}: {e}"))?;
                problem = Problem::from_toml(&at_photo, &file)?;
                let measured = problem.dimensional.as_ref().map_or(f64::NAN, |d| d.volume);
                if (measured / given - 1.0).abs() > 0.01 {
                    eprintln!(
                        "warning: {pname}: the profile's volume {measured:.4} µL replaces the configuration's volume = {given} µL"
                    );
                }
                at_photo
            } else {
                text
            };
            let fit = floatdrop::fit::fit(&problem, &data, &free).map_err(|e| anyhow::anyhow!("{pname}: {e}"))?;
            let ratios = match &volumes {
                Some(path) => Some(
                    floatdrop::fit::volume_ratios_from_measures(path, fit.length_unit_mm)
                        .map_err(anyhow::Error::msg)?,
                ),
                None => None,
            };
            floatdrop::fit::write_outputs(&out, &fit, &data, &text, &file, &pname, ratios.as_deref())?;
            if let Some(r) = &ratios {
                sayln!("volume_ratios of the measured frames: {r:?}");
            }
            let in_units =
                problem.dimensional.as_ref().map_or(Vec::new(), |d| floatdrop::fit::estimates_in_units(&fit, d));
            for est in fit.estimates.iter().chain(&in_units) {
                sayln!(
                    "{:>16} = {:>12.6} ± {:.1e}   (start {:.6})",
                    est.name,
                    est.value,
                    est.standard_error,
                    est.start
                );
            }
            sayln!(
                "ℓ = {:.5} mm from the profile's volume; rms residual {:.2e} mm (max {:.2e}) over {} outline and {} oil-surface points; {} iterations",
                fit.length_unit_mm,
                fit.rms_mm,
                fit.max_mm,
                fit.points,
                fit.meniscus_points,
                fit.iterations
            );
            sayln!("wrote {} (solve it to predict the deflated shapes)", out.join("fitted.toml").display());
            for w in &fit.warnings {
                eprintln!("warning: {pname}: {w}");
            }
            Ok(())
        }
        Command::Compare { profiles, fit, predicted, out } => {
            let ell = floatdrop::compare::length_unit_from_fit(&fit).map_err(anyhow::Error::msg)?;
            let states = floatdrop::compare::predicted_states(&predicted).map_err(anyhow::Error::msg)?;
            let rows = floatdrop::compare::compare_all(&profiles, ell, &states, &out)?;
            sayln!(
                "{:<40} {:>8} {:>8} {:>11} {:>8} {:>13}",
                "profile",
                "Ṽ",
                "state",
                "rms (mm)",
                "rms (px)",
                "surface (px)"
            );
            for row in &rows {
                match row {
                    Ok(c) => sayln!(
                        "{:<40} {:>8.4} {:>8.4} {:>11.3e} {:>8} {:>13}",
                        c.profile.file_name().map_or(c.profile.display().to_string(), |n| n.to_string_lossy().into()),
                        c.volume_ratio,
                        c.state_volume_ratio,
                        c.rms_mm,
                        c.mm_per_px.map_or("–".into(), |s| format!("{:.3}", c.rms_mm / s)),
                        match (c.meniscus_points, c.mm_per_px) {
                            (0, _) => "–".into(),
                            (_, Some(s)) => format!("{:.3}", c.meniscus_rms_mm / s),
                            (_, None) => format!("{:.3e} mm", c.meniscus_rms_mm),
                        }
                    ),
                    Err(e) => eprintln!("{e}"),
                }
            }
            let ok = rows.iter().filter(|r| r.is_ok()).count();
            if ok == 0 {
                anyhow::bail!(
                    "no profile could be compared (reasons above and in {})",
                    out.join("compare.csv").display()
                );
            }
            sayln!("{ok} of {} profiles compared; wrote {}", rows.len(), out.join("compare.csv").display());
            Ok(())
        }
        Command::Bench { quick, draws } => {
            floatdrop::bench::run(&mut std::io::stdout().lock(), quick, draws.into())?;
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
