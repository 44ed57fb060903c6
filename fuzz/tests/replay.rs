//! Every seed and every kept regression of every target runs without a
//! panic, and a short fixed-seed fuzz run of each target finds nothing (a
//! longer one: `cargo run --release -p dexwm-fuzz -- --seconds 30`).

use dexwm_fuzz::{TARGETS, execute, fuzz, quietly, regressions, seeds};

fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new().prefix(&format!("dexwm-fuzz-{name}-")).tempdir().expect("a temporary folder")
}

#[test]
fn every_target_has_seeds() {
    for target in TARGETS {
        let seeds = seeds(target).expect("the seeds are readable");
        assert!(!seeds.is_empty(), "{}: no seed in fuzz/corpus/{0} nor in the repository", target.name);
    }
}

#[test]
fn seeds_and_regressions_replay_without_a_panic() {
    for target in TARGETS {
        let dir = scratch(target.name);
        let inputs = seeds(target).unwrap().into_iter().chain(regressions(target).unwrap());
        for (path, bytes) in inputs {
            let failure = quietly(|| execute(target, &bytes, dir.path()));
            assert!(failure.is_none(), "{}: {}: {}", target.name, path.display(), failure.unwrap_or_default());
        }
    }
}

#[test]
fn a_short_fuzz_run_of_every_target_finds_nothing() {
    // Debug builds run these at a few hundred to a few thousand inputs per second.
    const EXECUTIONS: u64 = 1000;
    for target in TARGETS {
        let dir = scratch(target.name);
        let report = quietly(|| fuzz(target, 1, dir.path(), |n| n < EXECUTIONS, |_| {})).unwrap();
        assert_eq!(report.executions, EXECUTIONS);
        let found: Vec<String> =
            report.failures.iter().map(|(input, m)| format!("{} bytes: {m}", input.len())).collect();
        assert!(found.is_empty(), "{}: {found:?}", target.name);
    }
}
