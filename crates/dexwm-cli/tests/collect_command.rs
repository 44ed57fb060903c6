//! `dexwm collect`: a small pushing dataset, determinism across thread
//! counts, resume, and refusals.
#![allow(clippy::unwrap_used)]

use dexwm_data::DatasetReader;

mod common;
use common::{dexwm, text};
use std::process::Command;

#[test]
fn collect_writes_a_readable_dataset_identical_for_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    for (path, threads) in [(&a, "1"), (&b, "2")] {
        let o = dexwm(&[
            "collect",
            "--hand",
            "ability",
            "--episodes",
            "4",
            "--steps",
            "5",
            "--seed",
            "3",
            "--threads",
            threads,
            "--quiet",
            "--out",
            path.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let r = DatasetReader::open(&a).unwrap();
    assert_eq!(r.episodes().len(), 4);
    assert_eq!(r.episodes()[0].steps(), 6);
    assert_eq!(r.episodes()[0].info.hand, "ability");
    assert_eq!(r.episodes()[0].info.params["sampler"]["steps"], 5);
    assert_eq!(r.episodes()[0].info.params["pushing"]["frames_per_step"], 24);
    assert!(r.attachments().iter().any(|x| x.name == "hands/ability/hand.urdf"));
}

#[test]
fn resume_completes_an_interrupted_file() {
    let dir = tempfile::tempdir().unwrap();
    let (full, part) = (dir.path().join("full.mcap"), dir.path().join("part.mcap"));
    let args = |episodes: &str, out: &std::path::Path, resume: bool| {
        let mut v = vec!["collect", "--hand", "leap", "--steps", "4", "--quiet", "--episodes"]
            .into_iter()
            .map(String::from)
            .collect::<Vec<_>>();
        v.push(episodes.into());
        v.push("--out".into());
        v.push(out.to_str().unwrap().into());
        if resume {
            v.push("--resume".into());
        }
        v
    };
    let run = |v: Vec<String>| dexwm(&v.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(run(args("5", &full, false)).status.success());
    assert!(run(args("2", &part, false)).status.success());
    let o = run(args("5", &part, true));
    assert!(o.status.success(), "{}", text(&o));
    let (f, p) = (DatasetReader::open(&full).unwrap(), DatasetReader::open(&part).unwrap());
    assert_eq!(p.episodes().len(), 5);
    for e in 0..5 {
        assert_eq!(f.episode(e).unwrap(), p.episode(e).unwrap(), "episode {e}");
    }
    // Resuming with another hand is refused.
    let mut other = args("6", &part, true);
    other[2] = "ability".into();
    let o = run(other);
    assert!(!o.status.success() && text(&o).contains("--resume needs the same hand"), "{}", text(&o));
    // So is resuming with another sampler, and the file keeps its episodes.
    let mut longer = args("6", &part, true);
    longer[4] = "5".into();
    let o = run(longer);
    assert!(!o.status.success() && text(&o).contains("sampler.steps is 4 in the file, 5 now"), "{}", text(&o));
    assert_eq!(DatasetReader::open(&part).unwrap().episodes().len(), 5);
}

/// SIGKILL in the middle of a run loses only the episode in flight: the file
/// reads with every finished episode, and `--resume` completes it to the same
/// episodes (every array) as a run that was never interrupted.
#[cfg(unix)]
#[test]
fn a_killed_collection_keeps_its_finished_episodes_and_resumes_to_the_same_data() {
    let dir = tempfile::tempdir().unwrap();
    let (killed, full) = (dir.path().join("killed.mcap"), dir.path().join("full.mcap"));
    let args = |episodes: &str, out: &std::path::Path| {
        ["collect", "--hand", "leap", "--steps", "4", "--quiet", "--threads", "1", "--episodes", episodes, "--out"]
            .into_iter()
            .map(String::from)
            .chain([out.to_str().unwrap().to_string()])
            .collect::<Vec<_>>()
    };
    let mut child = Command::new(env!("CARGO_BIN_EXE_dexwm")).args(args("100000", &killed)).spawn().unwrap();
    // Kill once at least three episodes are on disk (the reader recovers an unfinished file).
    let started = std::time::Instant::now();
    let finished = loop {
        std::thread::sleep(std::time::Duration::from_millis(20));
        let n = DatasetReader::open(&killed).map(|r| r.episodes().len()).unwrap_or(0);
        if n >= 3 || started.elapsed().as_secs() > 120 {
            break n;
        }
    };
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(finished >= 3, "no episodes on disk after 120 s");
    let kept = DatasetReader::open(&killed).unwrap();
    let k = kept.episodes().len();
    assert!(k >= finished, "{k} episodes after the kill, {finished} seen before it");
    assert!(kept.recovery().is_some(), "an unfinished file is read by recovery");
    drop(kept);
    // Resume to k + 2 and compare with an uninterrupted run of k + 2.
    let total = (k + 2).to_string();
    let mut resume = args(&total, &killed);
    resume.push("--resume".into());
    let run = |v: Vec<String>| dexwm(&v.iter().map(String::as_str).collect::<Vec<_>>());
    let o = run(resume);
    assert!(o.status.success(), "{}", text(&o));
    assert!(run(args(&total, &full)).status.success());
    let (r, f) = (DatasetReader::open(&killed).unwrap(), DatasetReader::open(&full).unwrap());
    assert_eq!(r.episodes().len(), k + 2);
    for e in 0..k + 2 {
        assert_eq!(r.episode(e).unwrap(), f.episode(e).unwrap(), "episode {e}");
    }
}

#[test]
fn resuming_a_reshaping_file_on_another_table_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (out, slip) = (dir.path().join("clay.mcap"), dir.path().join("slip.toml"));
    std::fs::write(&slip, "[reshaping.solver]\nfloor = \"slip\"\n").unwrap();
    let args = |episodes: &str, extra: &[&str]| {
        let mut v = vec!["collect", "--hand", "ability", "--task", "reshaping", "--steps", "2", "--quiet"];
        v.extend_from_slice(&["--episodes", episodes, "--out", out.to_str().unwrap()]);
        v.extend_from_slice(extra);
        v.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let run = |v: Vec<String>| dexwm(&v.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(run(args("1", &[])).status.success());
    let o = run(args("2", &["--resume", "--config", slip.to_str().unwrap()]));
    let msg = text(&o);
    assert!(
        !o.status.success() && msg.contains("reshaping.solver.floor is \"glued\" in the file, \"slip\" now"),
        "{msg}"
    );
    assert_eq!(DatasetReader::open(&out).unwrap().episodes().len(), 1);
}

#[test]
fn collect_refuses_what_it_cannot_do() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.mcap");
    let cfg0 = dir.path().join("dt.toml");
    std::fs::write(&cfg0, "[reshaping.solver]\ndt = 0.01\n").unwrap();
    let o = dexwm(&[
        "collect",
        "--hand",
        "leap",
        "--task",
        "reshaping",
        "--config",
        cfg0.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && text(&o).contains("unstable"), "{}", text(&o));
    assert!(!out.exists(), "a refused configuration writes no file");
    let o = dexwm(&["collect", "--hand", "leap", "--task", "pouring", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("pouring"), "{}", text(&o));
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, "[pushing]\nbox_mass = -1.0\n").unwrap();
    let o = dexwm(&["collect", "--hand", "leap", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("pushing.box_mass"), "{}", text(&o));
    std::fs::write(&cfg, "[pushing]\nbox_colour = 1\n").unwrap();
    let o = dexwm(&["collect", "--hand", "leap", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("box_colour"), "{}", text(&o));
}

#[test]
fn ctrl_c_keeps_the_completed_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("int.mcap");
    let child = Command::new(env!("CARGO_BIN_EXE_dexwm"))
        .args([
            "collect",
            "--hand",
            "shadow",
            "--episodes",
            "100000",
            "--threads",
            "1",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let kill = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let r = DatasetReader::open(&out).unwrap();
    assert!(r.recovery().is_none(), "an interrupted run still finishes its file");
    assert!(!r.episodes().is_empty() && r.episodes().len() < 100000);
}

#[test]
fn collect_reshaping_writes_tracked_clay_particles() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("clay.mcap");
    let cfg = dir.path().join("small.toml");
    // A small, quick block; the physics is covered by dexwm-sim's own tests.
    std::fs::write(&cfg, "[reshaping]\nblock_size = [0.03, 0.03, 0.02]\nsubsteps_per_step = 10\nn_object = 100\n")
        .unwrap();
    let o = dexwm(&[
        "collect",
        "--hand",
        "xhand",
        "--task",
        "reshaping",
        "--episodes",
        "2",
        "--steps",
        "2",
        "--config",
        cfg.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let r = DatasetReader::open(&out).unwrap();
    assert_eq!(r.episodes().len(), 2);
    let e = r.episode(1).unwrap();
    assert_eq!(e.info.task, dexwm_data::Task::Reshaping);
    assert_eq!(e.object.shape(), [3, 100, 3]);
    assert_eq!(e.hand.shape(), [3, 200, 3]);
    assert!(e.object_pose.is_none());
    assert!(r.episodes()[0].info.params["episode"]["skill"].is_string());
}

#[test]
fn a_reshaping_run_resumed_in_the_middle_of_a_clay_gives_the_same_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("small.toml");
    std::fs::write(
        &cfg,
        "[reshaping]\nblock_size = [0.03, 0.03, 0.02]\nsubsteps_per_step = 10\nn_object = 100\n\
         [reshape_sampler]\nskills_per_clay = 2\n",
    )
    .unwrap();
    let run = |episodes: &str, out: &std::path::Path, resume: bool| {
        let mut v =
            vec!["collect", "--hand", "ability", "--task", "reshaping", "--steps", "2", "--quiet", "--seed", "5"];
        v.extend(["--config", cfg.to_str().unwrap(), "--episodes", episodes, "--out", out.to_str().unwrap()]);
        if resume {
            v.push("--resume");
        }
        let o = dexwm(&v);
        assert!(o.status.success(), "{}", text(&o));
    };
    let (full, part) = (dir.path().join("full.mcap"), dir.path().join("part.mcap"));
    run("3", &full, false);
    run("1", &part, false);
    run("3", &part, true);
    let (f, p) = (DatasetReader::open(&full).unwrap(), DatasetReader::open(&part).unwrap());
    assert_eq!(p.episodes().len(), 3);
    for e in 0..3 {
        assert_eq!(f.episode(e).unwrap(), p.episode(e).unwrap(), "episode {e}");
    }
    // The second skill on a clay starts from the clay the first left; the next clay is a fresh block.
    let (e0, e1, e2) = (f.episode(0).unwrap(), f.episode(1).unwrap(), f.episode(2).unwrap());
    assert_eq!(e1.object.step(0), e0.object.step(e0.object.steps() - 1));
    assert_eq!(e2.object.step(0), e0.object.step(0));
    assert_eq!(f.episodes()[1].info.params["episode"]["skill_on_clay"], 1);
    assert_eq!(f.episodes()[2].info.params["episode"]["clay"], 1);
}

#[test]
fn eval_reports_per_hand_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d.mcap");
    let model = dir.path().join("m.safetensors");
    let o = dexwm(&[
        "collect",
        "--hand",
        "ability",
        "--episodes",
        "2",
        "--steps",
        "4",
        "--quiet",
        "--out",
        data.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let mut net =
        dexwm_graph::DpiNet::random(dexwm_graph::DpiConfig { hidden: 16, ..dexwm_graph::DpiConfig::pushing() }, 1);
    // A do-nothing head: predictions equal the current state, so the metrics are those of no motion.
    for layer in net.predictor.layers.iter_mut().rev().take(1) {
        layer.weight.iter_mut().for_each(|w| *w = 0.0);
        layer.bias.iter_mut().for_each(|b| *b = 0.0);
    }
    net.save(&model).unwrap();
    let o = dexwm(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--horizon",
        "2",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let one = &v["ability"]["one_step"];
    assert_eq!(one["samples"], 8);
    // The do-nothing MSE from the data itself.
    let r = DatasetReader::open(&data).unwrap();
    let mut mse = 0.0;
    for e in 0..2 {
        let ep = r.episode(e).unwrap();
        for t in 0..4 {
            let (a, b) = (ep.object.step(t), ep.object.step(t + 1));
            mse += a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>() / a.len() as f64;
        }
    }
    assert!((one["mse"].as_f64().unwrap() - mse / 8.0).abs() < 1e-9 + 1e-6 * mse, "{one} vs {}", mse / 8.0);
    assert_eq!(v["ability"]["2_step"]["samples"], 4);
    // The baseline row is doing nothing, which the zero head reproduces.
    let still = &v["ability"]["do_nothing"]["one_step"]["mse"];
    assert!((still.as_f64().unwrap() - mse / 8.0).abs() < 1e-9 + 1e-6 * mse, "{still}");
    let o = dexwm(&["eval", "--model", data.to_str().unwrap(), "--data", data.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("not a safetensors file"), "{}", text(&o));
}

#[test]
fn eval_of_one_skill_scores_only_its_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d.mcap");
    let model = dir.path().join("m.safetensors");
    let strokes = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/collect/with_strokes.toml");
    let args =
        ["collect", "--hand", "ability", "--task", "reshaping", "--episodes", "4", "--steps", "3", "--seed", "5"];
    let o = dexwm(&[&args[..], &["--quiet", "--config", strokes, "--out", data.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", text(&o));
    dexwm_graph::DpiNet::random(dexwm_graph::DpiConfig { hidden: 16, ..dexwm_graph::DpiConfig::reshaping() }, 1)
        .save(&model)
        .unwrap();
    let r = DatasetReader::open(&data).unwrap();
    let skills: Vec<String> =
        (0..4).map(|e| r.episode(e).unwrap().info.params["episode"]["skill"].as_str().unwrap().to_string()).collect();
    let eval = |skill: &str| {
        let (m, d) = (model.to_str().unwrap(), data.to_str().unwrap());
        dexwm(&["eval", "--model", m, "--data", d, "--horizon", "1", "--json", "--skill", skill])
    };
    let o = eval(&skills[0]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let of_skill = skills.iter().filter(|s| **s == skills[0]).count();
    assert_eq!(v["ability"]["one_step"]["samples"], 3 * of_skill, "{skills:?}");
    // A skill the file does not hold: the error names the ones it does.
    let absent = dexwm_kin::Skill::ALL
        .map(|s| s.name())
        .into_iter()
        .find(|n| !skills.iter().any(|s| s == n))
        .expect("seed 5 draws fewer than four skills in four episodes");
    let o = eval(absent);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains(&format!("no episodes of skill {absent}")), "{}", text(&o));
    assert!(text(&o).contains(&skills[0]), "{}", text(&o));
    let o = eval("palm_slap");
    assert!(!o.status.success() && text(&o).contains("expected one of fingers_pinch"), "{}", text(&o));
}

#[test]
fn collect_in_the_pseudo_real_domain_writes_perceived_real_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("small.toml");
    std::fs::write(
        &config,
        "[reshaping]\nblock_size = [0.04, 0.04, 0.03]\nsubsteps_per_step = 30\nn_object = 100\nn_hand = 50\n\
         [pseudo_real]\nnoise_per_metre = 0.003\n",
    )
    .unwrap();
    let out = dir.path().join("pr.mcap");
    let args = |domain: &str, task: &str| -> Vec<String> {
        [
            "collect",
            "--hand",
            "ability",
            "--task",
            task,
            "--domain",
            domain,
            "--episodes",
            "2",
            "--steps",
            "3",
            "--quiet",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain(["--config".into(), config.to_str().unwrap().into(), "--out".into(), out.to_str().unwrap().into()])
        .collect()
    };
    let run = |a: Vec<String>| dexwm(&a.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    let o = run(args("pseudo-real", "reshaping"));
    assert!(o.status.success(), "{}", text(&o));
    let r = DatasetReader::open(&out).unwrap();
    let e = r.episode(0).unwrap();
    assert_eq!(e.info.domain, dexwm_data::Domain::Real);
    assert!(!e.info.object_correspondence);
    assert_eq!(e.info.params["pseudo_real"]["noise_per_metre"], 0.003);
    assert_eq!(e.object.points(0).unwrap().len(), 100);
    for (domain, task, needle) in [("pseudo-real", "pushing", "reshaping only"), ("lab", "reshaping", "unknown domain")]
    {
        let o = run(args(domain, task));
        assert!(!o.status.success() && text(&o).contains(needle), "{}", text(&o));
    }
}

#[test]
fn collect_without_out_writes_a_file_named_after_the_hand_and_task_here() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_dexwm"))
        .args(["collect", "--hand", "leap", "--episodes", "2", "--steps", "3", "--quiet"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let file = dir.path().join("leap_pushing.mcap");
    assert!(text(&o).contains("leap_pushing.mcap"), "says where: {}", text(&o));
    assert_eq!(DatasetReader::open(&file).unwrap().episodes().len(), 2);
}

#[test]
fn negative_numbers_are_taken_as_values() {
    // The values parse; `--samples 1` then stops the run before any planning.
    let o =
        dexwm(&["plan", "--task", "pushing", "--target-yaw", "-0.6", "--target-xy", "-0.04,0.03", "--samples", "1"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("at least 2 samples"), "{}", text(&o));
}

#[test]
fn eval_on_a_dataset_without_episodes_fails() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.mcap");
    dexwm_data::DatasetWriter::create(&empty).unwrap().finish().unwrap();
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/reshaping.safetensors");
    let o = dexwm(&["eval", "--model", model, "--data", empty.to_str().unwrap()]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("empty.mcap") && text(&o).contains("no episodes"), "{}", text(&o));
}

#[test]
fn the_example_collection_configs_parse() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/collect");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let config: dexwm_sim::CollectConfig =
            toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        if path.file_stem().is_some_and(|s| s == "embedded_reshaping_v1") {
            // The embedded model's data: uncapped, centred skills.
            assert_eq!(config.reshaping.max_hand_speed, None);
            assert_eq!(config.reshape_sampler.footprint_margin, None);
        }
        if path.file_stem().is_some_and(|s| s == "with_strokes") {
            // The stroke model's data: all four skills.
            assert_eq!(config.reshape_sampler.skills, dexwm_kin::Skill::ALL.to_vec());
        }
        n += 1;
    }
    assert!(n >= 1, "{n} example collection configs");
}

#[test]
fn eval_with_a_motion_gate_scores_the_planners_gated_predictions() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d.mcap");
    let model = dir.path().join("m.safetensors");
    let args =
        ["collect", "--hand", "ability", "--task", "reshaping", "--episodes", "2", "--steps", "3", "--seed", "9"];
    let o = dexwm(&[&args[..], &["--quiet", "--out", data.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", text(&o));
    dexwm_graph::DpiNet::random(dexwm_graph::DpiConfig { hidden: 16, ..dexwm_graph::DpiConfig::reshaping() }, 2)
        .save(&model)
        .unwrap();
    let eval = |gate: &[&str]| {
        let (m, d) = (model.to_str().unwrap(), data.to_str().unwrap());
        let o = dexwm(&[&["eval", "--model", m, "--data", d, "--horizon", "3", "--json"][..], gate].concat());
        assert!(o.status.success(), "{}", text(&o));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["ability"].clone()
    };
    let (plain, wide, held) = (eval(&[]), eval(&["--motion-gate", "1e6"]), eval(&["--motion-gate", "1e-6"]));
    // The random weights throw the clay metres: the gate must be wider than that.
    assert_eq!(plain, wide, "a gate wider than the scene changes nothing");
    // A 1 µm gate holds every particle: the model scores as doing nothing, one step and three.
    for h in ["one_step", "3_step"] {
        assert_eq!(held[h]["mse"], held["do_nothing"][h]["mse"], "{h}: {held}");
        assert_ne!(plain[h]["mse"], plain["do_nothing"][h]["mse"], "{h}: the random model moves the clay");
    }
    let (m, d) = (model.to_str().unwrap(), data.to_str().unwrap());
    let o = dexwm(&["eval", "--model", m, "--data", d, "--motion-gate=-0.01"]);
    assert!(!o.status.success() && text(&o).contains("motion gate"), "{}", text(&o));
}
