//! `dexwm-fuzz`: runs the parsers' fuzz targets for a while and reports.
//!
//! ```text
//! cargo run --release -p dexwm-fuzz -- --seconds 30            # every target, 30 s each
//! cargo run --release -p dexwm-fuzz -- --target ply --seconds 300 --save
//! ```
//! The input in flight is kept at `fuzz/artifacts/<target>/in-flight`, so an
//! input that aborts the process (an allocation over the limit) is not lost;
//! `--save` copies every failing input to `fuzz/regressions/<target>/`, where
//! `cargo test -p dexwm-fuzz` replays it from then on.

use clap::Parser;
use dexwm_fuzz::{TARGETS, Target, fuzz, fuzz_dir, input_name, quietly};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(about = "Fuzz dexwm's parsers (stable Rust, seeded mutations of fuzz/corpus)")]
struct Args {
    /// Only this target (default: all of them): ply, safetensors, mcap, urdf, hand_spec, cameras,
    /// depth_png, stl, obj, dae, psyonic, dynamixel, xhand.
    #[arg(long)]
    target: Option<String>,
    /// Seconds per target.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Seed of the mutations (a run is reproducible from it, up to the number of executions).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Copy every failing input to fuzz/regressions/<target>/.
    #[arg(long)]
    save: bool,
    /// Feed this one file to --target (to reproduce a failure) instead of fuzzing.
    #[arg(long, requires = "target")]
    replay: Option<std::path::PathBuf>,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let chosen: Vec<&Target> = TARGETS.iter().filter(|t| args.target.as_deref().is_none_or(|n| n == t.name)).collect();
    if chosen.is_empty() {
        let names: Vec<&str> = TARGETS.iter().map(|t| t.name).collect();
        eprintln!("dexwm-fuzz: error: no target {:?}; the targets are {}", args.target, names.join(", "));
        return std::process::ExitCode::from(2);
    }
    if let Some(file) = &args.replay {
        let input = match std::fs::read(file) {
            Ok(bytes) => bytes,
            Err(e) => {
                eprintln!("dexwm-fuzz: error: {}: {e}", file.display());
                return std::process::ExitCode::FAILURE;
            }
        };
        let scratch = std::env::temp_dir().join(format!("dexwm-fuzz-replay-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&scratch);
        let start = Instant::now();
        let failure = dexwm_fuzz::execute(chosen[0], &input, &scratch);
        let _ = std::fs::remove_dir_all(&scratch);
        println!(
            "{}: {} bytes in {:.3} s: {}",
            file.display(),
            input.len(),
            start.elapsed().as_secs_f64(),
            failure.as_deref().unwrap_or("no failure")
        );
        return if failure.is_some() { std::process::ExitCode::FAILURE } else { std::process::ExitCode::SUCCESS };
    }
    let mut failed = false;
    println!("{:<12} {:>12} {:>10} {:>9}  what", "target", "executions", "per second", "failures");
    for target in chosen {
        let artifacts = fuzz_dir().join("artifacts").join(target.name);
        let scratch = artifacts.join("scratch");
        if let Err(e) = std::fs::create_dir_all(&scratch) {
            eprintln!("dexwm-fuzz: error: {}: {e}", scratch.display());
            return std::process::ExitCode::FAILURE;
        }
        let in_flight = artifacts.join("in-flight");
        let start = Instant::now();
        let limit = Duration::from_secs_f64(args.seconds);
        let report = quietly(|| {
            fuzz(
                target,
                args.seed,
                &scratch,
                |n| n % 64 != 0 || start.elapsed() < limit,
                |input| {
                    let _ = std::fs::write(&in_flight, input);
                },
            )
        });
        let report = match report {
            Ok(r) => r,
            Err(e) => {
                eprintln!("dexwm-fuzz: error: {}: reading the seeds: {e}", target.name);
                return std::process::ExitCode::FAILURE;
            }
        };
        let _ = std::fs::remove_file(&in_flight);
        let rate = report.executions as f64 / start.elapsed().as_secs_f64();
        println!(
            "{:<12} {:>12} {:>10.0} {:>9}  {}",
            target.name,
            report.executions,
            rate,
            report.failures.len(),
            target.about
        );
        for (input, message) in &report.failures {
            failed = true;
            eprintln!("  {}: {} bytes: {message}", target.name, input.len());
            if args.save {
                let dir = fuzz_dir().join("regressions").join(target.name);
                let path = dir.join(input_name(input));
                if let Err(e) = std::fs::create_dir_all(&dir).and_then(|_| std::fs::write(&path, input)) {
                    eprintln!("dexwm-fuzz: error: {}: {e}", path.display());
                }
            }
        }
    }
    if failed { std::process::ExitCode::FAILURE } else { std::process::ExitCode::SUCCESS }
}
