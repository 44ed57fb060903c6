//! `dexwm plan` on the embedded default model toward a reachable target, and
//! `dexwm target`: outputs, the cost going down, and refusals.
#![allow(clippy::unwrap_used)]

use dexwm_data::{DatasetReader, read_ply};
use std::path::Path;

mod common;
use common::{dexwm, repo, text};

/// The `summary.json` of a run written to `out`.
fn read_summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_closed_loop_on_the_default_model_lowers_the_cost_of_a_reachable_target() {
    let dir = tempfile::tempdir().unwrap();
    let target = repo().join("examples/targets/press.ply");
    let out = dir.path().join("run");
    let o = dexwm(&[
        "plan",
        "--target",
        target.to_str().unwrap(),
        "--max-skills",
        "2",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let summary = read_summary(&out);
    let (start, end) = (summary["start"]["total"].as_f64().unwrap(), summary["end"]["total"].as_f64().unwrap());
    assert!(end < start, "CD+EMD {start} -> {end}: {}", text(&o));
    assert_eq!(summary["model"], "embedded default");
    assert_eq!(
        summary["members"],
        dexwm_plan::DEFAULT_RESHAPING_ENSEMBLE.len(),
        "the embedded reshaping default is an ensemble"
    );
    // Outputs: the trajectory as a dataset (one episode per skill), the final state, a picture.
    let r = DatasetReader::open(out.join("trajectory.mcap")).unwrap();
    assert_eq!(r.episodes().len() as u64, summary["skills"].as_u64().unwrap());
    assert_eq!(read_ply(out.join("final.ply")).unwrap().points.len(), 300);
    assert!(std::fs::metadata(out.join("final.png")).unwrap().len() > 1000);
    assert!(summary.get("dense").is_none(), "press.ply has only the model's 300 points");
    assert_eq!(summary["precision"], "f32", "f32 unless --precision says otherwise");
}

/// `--precision bf16` plans where the CPU has AVX512_BF16 and says why not elsewhere.
#[test]
fn plan_runs_its_models_in_bf16_where_the_cpu_can() {
    let dir = tempfile::tempdir().unwrap();
    let target = repo().join("examples/targets/press.ply");
    let out = dir.path().join("run");
    let t = target.to_str().unwrap();
    let args =
        ["plan", "--target", t, "--precision", "bf16", "--max-skills", "1", "--samples", "4", "--iterations", "1"];
    let o = dexwm(&[&args[..], &["--quiet", "--out", out.to_str().unwrap()]].concat());
    if dexwm_graph::bf16::supported() {
        assert!(o.status.success(), "{}", text(&o));
        assert_eq!(read_summary(&out)["precision"], "bf16");
    } else {
        assert!(!o.status.success() && text(&o).contains("AVX512_BF16"), "{}", text(&o));
    }
}

/// A target file with 1,000 points (the example letters) also scores the whole
/// clay at 1,000 points; `--dense-points 0` turns that off.
#[test]
fn plan_scores_the_whole_clay_against_a_dense_target() {
    let dir = tempfile::tempdir().unwrap();
    let target = repo().join("examples/targets/X.ply");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec!["plan", "--target", target.to_str().unwrap(), "--max-skills", "0", "--quiet"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let o = dexwm(&args);
        assert!(o.status.success(), "{}", text(&o));
        (read_summary(&out), text(&o))
    };
    let (summary, line) = run("dense", &[]);
    let dense = &summary["dense"];
    assert_eq!(dense["points"], 1000);
    assert_eq!(dense["start"], dense["end"], "no skill was carried out");
    let (sparse, dense_total) =
        (summary["start"]["total"].as_f64().unwrap(), dense["start"]["total"].as_f64().unwrap());
    // The block against the X: the same shapes, with less of the sampling's floor in the figure.
    assert!(dense_total < sparse && dense_total > 0.5 * sparse, "{dense_total} against {sparse}");
    assert!(line.contains("at 1000 particles"), "{line}");
    let (off, _) = run("off", &["--dense-points", "0"]);
    assert!(off.get("dense").is_none());
    assert_eq!(off["start"], summary["start"]);
}

/// `--model` given twice plans with an ensemble of the two: every plan carries
/// both members' predicted costs, and the candidates' score is their mean.
#[test]
fn plan_takes_an_ensemble_of_models() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let model = repo().join("models/reshaping.safetensors");
    let other = repo().join("models/reshaping_capped.safetensors");
    let o = dexwm(&[
        "plan",
        "--target",
        repo().join("examples/targets/press.ply").to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--model",
        other.to_str().unwrap(),
        "--samples",
        "4",
        "--iterations",
        "1",
        "--max-skills",
        "1",
        "--motion-gate",
        "0.03",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let summary = read_summary(&out);
    assert_eq!(summary["members"], 2);
    // The flag lands in the recorded planner config, which every member predicts with.
    assert!((summary["config"]["planner"]["motion_gate"].as_f64().unwrap() - 0.03).abs() < 1e-6);
    assert_eq!(summary["model"], format!("{} + {}", model.display(), other.display()));
    for u in summary["updates"].as_array().unwrap() {
        let members: Vec<f64> =
            u["plan"]["member_costs"].as_array().unwrap().iter().map(|c| c.as_f64().unwrap()).collect();
        assert_eq!(members.len(), 2);
        assert!((u["plan"]["cost"].as_f64().unwrap() - (members[0] + members[1]) / 2.0).abs() < 1e-12, "{u}");
    }
}

/// A hand that is not built in, written from docs/hands.md (examples/hands/trident): the skills
/// are placed from its finger groups, carried out, and touch the clay.
#[test]
fn plan_runs_end_to_end_with_a_hand_given_as_urdf_and_spec() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trident");
    let hand = repo().join("examples/hands/trident");
    let o = dexwm(&[
        "plan",
        "--urdf",
        hand.join("trident.urdf").to_str().unwrap(),
        "--hand-spec",
        hand.join("trident.toml").to_str().unwrap(),
        "--target",
        repo().join("examples/targets/press.ply").to_str().unwrap(),
        "--max-skills",
        "1",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let summary = read_summary(&out);
    assert_eq!(summary["hand"], "trident");
    let executed: Vec<&serde_json::Value> =
        summary["updates"].as_array().unwrap().iter().flat_map(|u| u["executed"].as_array().unwrap()).collect();
    assert_eq!(executed.len(), 1, "{}", text(&o));
    // The skill was carried out and moved the clay by more than a millimetre, at a hand speed
    // within the simulator's cap.
    let skill = executed[0];
    assert_eq!(skill["done"], true);
    assert!(skill["clay_moved"].as_f64().unwrap() > 1e-3, "{skill}");
    assert!(
        skill["closest_approach"].as_f64().unwrap() < dexwm_plan::TOUCH_DISTANCE && skill["touched"] == true,
        "{skill}"
    );
    assert!(skill["peak_speed"].as_f64().unwrap() <= 1.0 + 1e-6, "{skill}");
    let r = DatasetReader::open(out.join("trajectory.mcap")).unwrap();
    assert_eq!(r.episodes().len(), 1);
}

#[test]
fn pushing_toward_a_target_pose_on_the_default_pushing_model_lowers_the_cost() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("push");
    let o = dexwm(&[
        "plan",
        "--task",
        "pushing",
        "--target-yaw",
        "0.3",
        "--target-xy",
        "0.06,-0.02",
        "--max-skills",
        "2",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let summary = read_summary(&out);
    let (start, end) = (summary["start"]["total"].as_f64().unwrap(), summary["end"]["total"].as_f64().unwrap());
    assert!(end < 0.8 * start, "CD+EMD {start} -> {end}: {}", text(&o));
    assert_eq!(summary["task"], "pushing");
    assert!((summary["target_pose"]["yaw"].as_f64().unwrap() - 0.3).abs() < 1e-4);
    let r = DatasetReader::open(out.join("trajectory.mcap")).unwrap();
    assert_eq!(r.episodes().len() as u64, summary["skills"].as_u64().unwrap());
    assert_eq!(read_ply(out.join("final.ply")).unwrap().points.len(), 100);
}

#[test]
fn plan_and_target_refuse_bad_input_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let small = dir.path().join("small.ply");
    let o = dexwm(&["target", "letter", "--letter", "T", "--points", "50", "--out", small.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    // A header that claims far more vertices than the file holds (it once aborted on the allocation).
    let huge = dir.path().join("huge.ply");
    let claim = "element vertex 99999999999999999\nproperty float x\nproperty float y\nproperty float z";
    std::fs::write(&huge, format!("ply\nformat ascii 1.0\n{claim}\nend_header\n0 0 0\n")).unwrap();
    for (args, needle) in [
        (vec!["plan", "--target", huge.to_str().unwrap()], "fewer elements than the header says"),
        (vec!["plan", "--target", small.to_str().unwrap()], "50 points"),
        (vec!["plan", "--target", "nope.ply"], "nope.ply"),
        (vec!["plan", "--target", small.to_str().unwrap(), "--preset", "huge"], "unknown preset"),
        (vec!["plan", "--target", small.to_str().unwrap(), "--task", "pushing"], "50 points"),
        (vec!["plan", "--task", "pushing", "--target-yaw", "0.3", "--target-xy", "1"], "two finite numbers"),
        (vec!["plan", "--task", "reshaping", "--target-yaw", "0.3"], "--target PLY is required"),
        (vec!["plan", "--task", "pushing"], "--target"),
        (vec!["plan", "--target", small.to_str().unwrap(), "--precision", "fp16"], "\"f32\" or \"bf16\""),
        (vec!["plan", "--target", small.to_str().unwrap(), "--motion-gate", "0"], "motion_gate must be a positive"),
        (vec!["target", "letter", "--letter", "7", "--out", "seven.ply"], "known letters"),
    ] {
        let o = dexwm(&args);
        assert!(!o.status.success());
        assert!(text(&o).contains(needle), "{args:?}: {}", text(&o));
    }
}

#[test]
fn the_committed_targets_are_what_the_generator_makes() {
    let dir = tempfile::tempdir().unwrap();
    let dense = dir.path().join("dense");
    let o = dexwm(&["target", "letters", "--only", "XRTA", "--points", "1000", "--out-dir", dense.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("same-shape floor of X at 1000 points"), "{}", text(&o));
    let o = dexwm(&["target", "letters", "--out-dir", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    for l in ["X", "R", "T", "A"] {
        let made = read_ply(dense.join(format!("{l}.ply"))).unwrap();
        let committed = read_ply(repo().join(format!("examples/targets/{l}.ply"))).unwrap();
        assert_eq!(made.points, committed.points, "{l}");
        // Farthest-point sampling keeps its first picks: the 300-point letter
        // is the dense one's first 300, and so is what the planner reads of it.
        let sparse = read_ply(dir.path().join(format!("{l}.ply"))).unwrap();
        assert_eq!(sparse.points[..], committed.points[..300], "{l}");
        let planned = dexwm_plan::read_target(&repo().join(format!("examples/targets/{l}.ply")), 300).unwrap();
        assert_eq!(planned, sparse.points, "{l}");
    }
}

#[test]
fn the_example_planner_configs_parse() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/configs");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let config: dexwm_plan::ClosedLoopConfig =
            toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        config.planner.validate().unwrap();
        n += 1;
    }
    assert!(n >= 2, "{n} example configs");
}
