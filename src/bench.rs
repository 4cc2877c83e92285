//! `floatdrop bench`: timings of the standard problems (SPEC §8; the
//! project's benchmarks live here, not in `cargo bench`). Each timing is
//! the median of repeated runs on a
//! warm process (the evaporation rows also give the best run, the figure
//! that is reproducible on a shared machine); the machine is named in the
//! output because timings on shared machines are only comparable as ratios
//! or on the same machine.
//!
//! - Reference solve (analytic guess, θw and Bo continuation) of the worked
//!   example at N = 100, 200, 400, 800 per curve: total time, Newton
//!   iterations, time per iteration (O(N) per iteration shows as a ratio
//!   ≈ 8 between N = 800 and 100).
//! - Evaporation path of the benchmark case (D = 0.6, γ1 = 2.5, γ2 = 1.8,
//!   Bo = 1, θw = −π/25, E = 18, ν = 0.5) with and without contact: to
//!   Ṽ = 0.69 at N = 100 and to Ṽ = 0.4 at N = 200 (and, not with --quick,
//!   400 with contact and 800 without).
//! - The contact path at N = 200 to Ṽ = 0.4 under `draws` round-off-level
//!   perturbations of the path pinning (not with --quick): range, median
//!   and mean of the Newton iterations — the effort is chaotic in the last
//!   digits and heavy-tailed, so one run is one draw — and the ratio of the
//!   draws' median time to that of runs without contact interleaved with
//!   them (robust to the machine's drift between rows).
//! - Parts of one Newton iteration at that path's contact state (not with
//!   --quick): evaluation, factorisation, solve and step limit, with and
//!   without the contact model, best of repeated calls.
//! - Sweep `paper-a` (9 points to Ṽ = 0.4, N = 200): wall time on 1 and on all
//!   cores, without contact and (not with --quick) with the preset's contact.
//! - Profile extraction of a 1280 × 1024 side view (the worked example at
//!   Ṽ = 0.75, blur 1 px, noise 3): one image in memory, and a 100-image
//!   sequence from PNG files (decode, extract, profile CSV, overlay) on 1 and
//!   on all cores.

use crate::config::{Parameters, Problem};
use crate::evaporation::{self, EvaporationOptions};
use crate::reference::{self, ReferenceOptions};
use std::io::{self, Write};
use std::time::{Duration, Instant};

/// The evaporation benchmark case of issue #3.
pub fn evaporation_case() -> Parameters {
    let mut p = Problem::worked_example().parameters;
    p.density_ratio = 0.6;
    p.bond = 1.0;
    p.young = Some([18.0, 18.0]);
    p
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

/// CPU model and core count, from /proc/cpuinfo where available.
pub fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    format!("{model}, {cores} cores")
}

/// Run the benchmarks, printing to `w`; `quick` runs fewer repetitions and
/// skips the N = 400 (contact) and N = 800 evaporation paths and the
/// `draws` perturbed contact paths.
pub fn run(w: &mut impl Write, quick: bool, draws: usize) -> io::Result<()> {
    writeln!(w, "floatdrop {} bench on {}", env!("CARGO_PKG_VERSION"), machine())?;
    writeln!(
        w,
        "threads per solve: {} (FLOATDROP_THREADS=1 for one; the sweeps run points in parallel instead)",
        crate::parallel::threads_per_solve()
    )?;
    writeln!(w, "\nreference solve, worked example (SPEC §6), from the analytic lens:")?;
    writeln!(w, "{:>6} {:>12} {:>10} {:>14}", "N", "total", "Newton its", "per iteration")?;
    let params = Problem::worked_example().parameters;
    let mut per_iter = Vec::new();
    for n in [100, 200, 400, 800] {
        let reps = if quick { 3 } else { (4000 / n).max(5) };
        let mut times = Vec::new();
        let mut its = 0;
        for _ in 0..reps {
            let t = Instant::now();
            let s = reference::solve(&params, &ReferenceOptions::new([n; 3])).map_err(io::Error::other)?;
            times.push(t.elapsed());
            its = s.stats.newton_iterations;
        }
        let t = median(times);
        let pi = t / its.max(1) as u32;
        per_iter.push(pi);
        writeln!(w, "{n:>6} {:>12.3?} {its:>10} {pi:>14.3?}", t)?;
    }
    writeln!(
        w,
        "time per iteration, N = 800 over N = 100: {:.2} (linear: 8)",
        per_iter[3].as_secs_f64() / per_iter[0].as_secs_f64()
    )?;

    writeln!(w, "\nevaporation path (D = 0.6, γ1 = 2.5, γ2 = 1.8, Bo = 1, θw = −π/25, E = 18, ν = 0.5):")?;
    writeln!(
        w,
        "{:>6} {:>6} {:>8} {:>7} {:>8} {:>12} {:>12} {:>8} {:>10} {:>10} {:>14}",
        "N", "to Ṽ", "contact", "levels", "threads", "median", "best", "steps", "Newton its", "coarse", "its per step"
    )?;
    let case = evaporation_case();
    let per_solve = crate::parallel::threads_per_solve();
    // (N, target, contact, threads per solve, two-level path without contact)
    let mut runs: Vec<(usize, f64, bool, usize, bool)> = vec![
        (100, 0.69, false, per_solve, true),
        (100, 0.69, true, per_solve, true),
        (200, 0.4, false, per_solve, true),
        (200, 0.4, false, per_solve, false),
    ];
    if per_solve > 1 {
        runs.push((200, 0.4, false, 1, true));
    }
    runs.push((200, 0.4, true, per_solve, true));
    if !quick {
        runs.push((400, 0.4, true, per_solve, true));
        runs.push((800, 0.4, false, per_solve, true));
    }
    // One thread per solve: inside a one-thread rayon pool (see crate::parallel).
    let serial = rayon::ThreadPoolBuilder::new().num_threads(1).build().map_err(io::Error::other)?;
    // The N = 200 path without contact, for the contact ratio below.
    let mut plain_200 = None;
    for (n, target, contact, threads, two_level) in runs {
        let reference = reference::solve(&case, &ReferenceOptions::new([n; 3])).map_err(io::Error::other)?;
        let laws = evaporation::laws(&case);
        let opts = EvaporationOptions {
            contact: contact.then(evaporation::ContactOptions::default),
            two_level,
            ..EvaporationOptions::default()
        };
        // The short paths are repeated more: on a shared machine the best
        // of many runs is the reproducible figure, the median the typical.
        let reps = match (quick, contact, n) {
            (true, _, _) | (_, true, 400..) => 1,
            (_, false, ..=200) => 20,
            _ => 3,
        };
        let mut times = Vec::new();
        let mut result = None;
        for _ in 0..reps {
            let t = Instant::now();
            let run = || evaporation::evaporate(&reference, laws, &[target], &opts, |_| {});
            let r = if threads == 1 { serial.install(run) } else { run() };
            times.push(t.elapsed());
            result = Some(r);
        }
        let on = if contact { "on" } else { "off" };
        if (n, contact, threads, two_level) == (200, false, per_solve, true) {
            plain_200 = Some(median(times.clone()));
        }
        match result.unwrap() {
            Ok(stats) => writeln!(
                w,
                "{n:>6} {target:>6} {on:>8} {levels:>7} {threads:>8} {:>12.3?} {:>12.3?} {:>8} {:>10} {:>10} {:>14.1}",
                median(times.clone()),
                times.iter().min().expect("at least one run"),
                stats.steps,
                stats.newton_iterations,
                stats.coarse_newton_iterations,
                stats.newton_iterations as f64 / stats.steps.max(1) as f64,
                levels = if stats.coarse_newton_iterations > 0 { 2 } else { 1 },
            )?,
            Err(e) => writeln!(
                w,
                "{n:>6} {target:>6} {on:>8} {:>7} {threads:>8} failed after {:.3?}: {e}",
                "",
                median(times)
            )?,
        }
    }
    let more = if quick { format!("the full bench adds {draws} draws") } else { format!("{draws} draws below") };
    writeln!(w, "(a contact row is one draw of an effort chaotic in the last digits: {more})")?;
    if !quick {
        perturbed_contact_rows(w, &case, plain_200, draws)?;
        contact_part_rows(w, &case)?;
    }
    sweep_rows(w, quick)?;
    extraction_rows(w, quick)?;
    Ok(())
}

/// The contact path at N = 200 under perturbations at round-off level: its
/// effort is chaotic (a barrier pair under a fold decides the lowering of ε
/// at the stop), so one run is one draw; path η × (1 + k·10⁻⁹) changes the
/// iterates at the 10⁻¹⁵ level and nothing physical (η is lowered at the stop).
/// The median and the mean are both printed: the effort is heavy-tailed.
/// Each draw follows a run of the same path without contact (the default
/// two-level path, then the single-level one), and the ratio is that of
/// the medians: a shared machine's speed drifts by up to
/// 1.5× over a bench, which a ratio of runs timed minutes apart inherits
/// (`plain`, the earlier row's median, is printed beside it). Each draw is
/// followed by the same draw on the single-level contact path (the default
/// one runs its coarse levels without contact at N = 200).
fn perturbed_contact_rows(
    w: &mut impl Write,
    case: &Parameters,
    plain: Option<Duration>,
    draws: usize,
) -> io::Result<()> {
    let reference = reference::solve(case, &ReferenceOptions::new([200; 3])).map_err(io::Error::other)?;
    let laws = evaporation::laws(case);
    let (mut times, mut plain_times, mut its, mut failed, mut retries) = (Vec::new(), Vec::new(), Vec::new(), 0, 0);
    let (mut single_times, mut single_contact_times) = (Vec::new(), Vec::new());
    for k in 1..=draws {
        for (two_level, times) in [(true, &mut plain_times), (false, &mut single_times)] {
            let opts = EvaporationOptions { two_level, ..EvaporationOptions::default() };
            let t = Instant::now();
            evaporation::evaporate(&reference, laws, &[0.4], &opts, |_| {}).map_err(io::Error::other)?;
            times.push(t.elapsed());
        }
        let mut opts = EvaporationOptions {
            contact: Some(evaporation::ContactOptions::default()),
            ..EvaporationOptions::default()
        };
        opts.continuation.path_pinning *= 1.0 + k as f64 * 1e-9;
        let t = Instant::now();
        match evaporation::evaporate(&reference, laws, &[0.4], &opts, |_| {}) {
            Ok(stats) => {
                times.push(t.elapsed());
                its.push(stats.newton_iterations);
                retries += stats.retries;
            }
            Err(_) => failed += 1,
        }
        // The same draw on the single-level contact path (below N = 400 a
        // contact path's coarse levels run without contact).
        let t = Instant::now();
        if evaporation::evaporate(&reference, laws, &[0.4], &EvaporationOptions { two_level: false, ..opts }, |_| {})
            .is_ok()
        {
            single_contact_times.push(t.elapsed());
        }
    }
    its.sort_unstable();
    let summary = match (its.first(), its.last()) {
        (Some(lo), Some(hi)) => {
            let (t, p, single) = (median(times), median(plain_times), median(single_times));
            let single_contact = if single_contact_times.is_empty() {
                "the single-level contact path run after each draw stopped every time".to_string()
            } else {
                let sc = median(single_contact_times);
                let ratio = t.as_secs_f64() / sc.as_secs_f64();
                format!("{ratio:.2}× the single-level contact path run after each draw (median {sc:.3?})")
            };
            let earlier =
                plain.map_or(String::new(), |e| format!("; {:.1}× the row above", t.as_secs_f64() / e.as_secs_f64()));
            let mean = its.iter().sum::<usize>() as f64 / its.len() as f64;
            format!(
                "Newton its {lo}…{hi} (median {}, mean {mean:.0}), median {t:.3?} = {:.2}× the path without contact \
                 run before each draw (two-level, median {p:.3?}{earlier}), {:.2}× its single-level run \
                 (median {single:.3?}); {single_contact}",
                its[its.len() / 2],
                t.as_secs_f64() / p.as_secs_f64(),
                t.as_secs_f64() / single.as_secs_f64()
            )
        }
        _ => "none complete".into(),
    };
    writeln!(
        w,
        "contact, N = 200, to Ṽ = 0.4, {draws} draws of path η × (1 + k·1e-9): {summary}, {retries} retries, {failed} stopped"
    )
}

/// Where a contact iteration's time goes: at the contact path's state at
/// Ṽ = 0.4 (N = 200), the best of repeated calls of each part of a Newton
/// iteration — evaluation of F and J, factorisation, solve, the collision
/// check's step limit — with the contact model and with the same state's
/// model without contact. An iteration of the contact path makes ≈ 1.6
/// evaluations, 1.2 step limits, 1 factorisation and 1.5 solves
/// (docs/method.md §4, "Where a contact iteration's time goes").
fn contact_part_rows(w: &mut impl Write, case: &Parameters) -> io::Result<()> {
    let reference = reference::solve(case, &ReferenceOptions::new([200; 3])).map_err(io::Error::other)?;
    let laws = evaporation::laws(case);
    let opts = EvaporationOptions { contact: Some(evaporation::ContactOptions::default()), ..Default::default() };
    let mut state = None;
    evaporation::evaporate(&reference, laws, &[0.4], &opts, |st| state = Some((st.model.clone(), st.x.to_vec())))
        .map_err(io::Error::other)?;
    let (with, x) = state.expect("the stop is handed out");
    let (mut without, _) = evaporation::current_model(&reference, laws, with.physics.pinning);
    without.physics = with.physics.clone();
    without.update_consistency_weights(&x);
    let pairs = with.contact().map_or(0, |cm| cm.candidates.len());
    writeln!(
        w,
        "\nparts of a Newton iteration at the contact state (N = 200, Ṽ = 0.4, {pairs} candidate pairs), best of 15 × 200 calls:"
    )?;
    writeln!(w, "{:>10} {:>12} {:>12} {:>12} {:>12}", "contact", "evaluation", "factor", "solve", "step limit")?;
    let best = |f: &mut dyn FnMut()| {
        (0..15)
            .map(|_| {
                let t = Instant::now();
                (0..200).for_each(|_| f());
                t.elapsed() / 200
            })
            .min()
            .expect("fifteen rounds")
    };
    for (name, model) in [("on", &with), ("off", &without)] {
        let (mut f, mut jac) = (vec![0.0; x.len()], vec![0.0; model.pattern().nnz()]);
        let mut ok = true;
        let evaluation = best(&mut || ok &= model.evaluate(&x, &mut f, Some(&mut jac)).is_ok());
        let mut lu = crate::linalg::KktSolver::new(model.pattern(), Some(&model.structure()));
        let factor = best(&mut || ok &= lu.factor(&jac).is_ok());
        let mut dx = f.clone();
        let solve = best(&mut || {
            dx.copy_from_slice(&f);
            ok &= lu.solve(&mut dx).is_ok();
        });
        dx.iter_mut().for_each(|v| *v = -*v);
        let limit = best(&mut || ok &= model.contact_step_limit(&x, &dx) > 0.0);
        if !ok {
            return Err(io::Error::other("a part of a Newton iteration failed at the converged contact state"));
        }
        writeln!(w, "{name:>10} {evaluation:>12.1?} {factor:>12.1?} {solve:>12.1?} {limit:>12.1?}")?;
    }
    Ok(())
}

/// Wall time of the paper-a sweep into a fresh temporary directory.
fn time_sweep(sweep: &crate::sweep::spec::Sweep, jobs: usize) -> io::Result<(Duration, usize)> {
    let dir = std::env::temp_dir().join(format!("floatdrop-bench-sweep-{}-{jobs}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let t = Instant::now();
    let opts = crate::sweep::RunOptions { jobs: Some(jobs), shard: None, progress: false };
    let r = crate::sweep::run(sweep, &dir, &opts).map_err(io::Error::other)?;
    let elapsed = t.elapsed();
    let _ = std::fs::remove_dir_all(&dir);
    Ok((elapsed, r.failed))
}

fn sweep_rows(w: &mut impl Write, quick: bool) -> io::Result<()> {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    writeln!(w, "\nsweep paper-a (9 points to Ṽ = 0.4, N = 200), wall time:")?;
    writeln!(
        w,
        "{:>8} {:>10} {:>10} {:>10} {:>14}",
        "contact",
        "1 core",
        format!("{cores} cores"),
        "speed-up",
        "not complete"
    )?;
    let mut sweep = crate::sweep::spec::Sweep::preset("paper-a").expect("preset");
    let cases: &[bool] = if quick { &[false] } else { &[false, true] };
    for &contact in cases {
        sweep.config.insert("contact".into(), toml::Value::Boolean(contact));
        let (t1, _) = time_sweep(&sweep, 1)?;
        let (tn, failed) = time_sweep(&sweep, cores)?;
        writeln!(
            w,
            "{:>8} {:>10.3?} {:>10.3?} {:>10.2} {:>14}",
            if contact { "on" } else { "off" },
            t1,
            tn,
            t1.as_secs_f64() / tn.as_secs_f64(),
            failed
        )?;
    }
    Ok(())
}

fn extraction_rows(w: &mut impl Write, quick: bool) -> io::Result<()> {
    use crate::sideview::extract::{ExtractOptions, Geometry, extract};
    let opts = crate::sideview::render::RenderOptions { blur: 1.0, noise: 3.0, ..Default::default() };
    let (img, truth) = crate::run::render(&Problem::worked_example(), Some(0.75), &opts).map_err(io::Error::other)?;
    let eo = ExtractOptions { scale: 1.0 / truth.scale, geometry: Geometry::Floating, threshold: None, cut_line: None };
    let reps = if quick { 5 } else { 21 };
    let mut times = Vec::new();
    for _ in 0..reps {
        let t = Instant::now();
        extract(&img, &eo).map_err(io::Error::other)?;
        times.push(t.elapsed());
    }
    writeln!(
        w,
        "\nprofile extraction, {}×{} px (target < 50 ms): {:.1?} per image",
        img.width(),
        img.height(),
        median(times)
    )?;
    let n = if quick { 20 } else { 100 };
    let dir = std::env::temp_dir().join(format!("floatdrop-bench-extract-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let paths: Vec<std::path::PathBuf> = (0..n).map(|k| dir.join(format!("frame_{k:04}.png"))).collect();
    for p in &paths {
        img.save(p).map_err(io::Error::other)?;
    }
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mut row = Vec::new();
    for jobs in [1, cores] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build().map_err(io::Error::other)?;
        let out = dir.join(format!("out{jobs}"));
        let t = Instant::now();
        pool.install(|| crate::sideview::extract_batch(&paths, &eo, &out, false)).map_err(io::Error::other)?;
        row.push(t.elapsed());
    }
    writeln!(
        w,
        "{n}-image sequence from PNG files: {:.2?} on 1 core, {:.2?} on {cores} (speed-up {:.2})",
        row[0],
        row[1],
        row[0].as_secs_f64() / row[1].as_secs_f64()
    )?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
