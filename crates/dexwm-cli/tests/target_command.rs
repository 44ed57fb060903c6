//! `dexwm target random`: random reachable targets, far enough from the start,
//! the same for the same seed, and regenerated exactly by the script it writes.
#![allow(clippy::unwrap_used)]

mod common;
use common::{dexwm, text};

#[test]
fn random_targets_are_seeded_far_from_the_start_and_regenerated_by_their_script() {
    let dir = tempfile::tempdir().unwrap();
    let make = |out: &std::path::Path| {
        let args = ["target", "random", "--hand", "ability", "--count", "2", "--skills", "1", "--seed", "5"];
        let o = dexwm(&[&args[..], &["--out-dir", out.to_str().unwrap()]].concat());
        assert!(o.status.success(), "{}", text(&o));
        text(&o)
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let printed = make(&a);
    make(&b);
    let distances: Vec<f64> = printed
        .lines()
        .filter_map(|l| l.trim().strip_prefix("CD+EMD from the start: "))
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(distances.len(), 2, "{printed}");
    assert!(distances.iter().all(|&d| d >= 0.015), "{printed}");
    let ply = |dir: &std::path::Path, i: usize| std::fs::read(dir.join(format!("ability_{i}.ply"))).unwrap();
    assert_ne!(ply(&a, 0), ply(&a, 1), "two draws made the same target");

    // The script regenerates the same clouds, and the same seed drew the same ones.
    let again = dir.path().join("again");
    let script = a.join("ability_random.toml");
    let o = dexwm(&["target", "reachable", "--script", script.to_str().unwrap(), "--out-dir", again.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    for i in 0..2 {
        assert_eq!(ply(&again, i), ply(&a, i), "target {i}: the script does not regenerate it");
        assert_eq!(ply(&b, i), ply(&a, i), "target {i}: the same seed drew another");
    }

    // Requests that make no target are refused with the reason.
    let o = dexwm(&["target", "random", "--skills", "0", "--out-dir", again.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(text(&o).contains("at least one skill"), "{}", text(&o));
}
