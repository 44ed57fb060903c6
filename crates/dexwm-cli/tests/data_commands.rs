//! `dexwm inspect`, `export` and `render` on a dataset written through
//! dexwm-data, and their refusal of bad input.
#![allow(clippy::unwrap_used)]

use dexwm_data::{DatasetWriter, Domain, EpisodeInfo, StepRecord, Task, read_ply};
use std::path::Path;

mod common;
use common::{dexwm, text};

fn write_dataset(path: &Path) {
    let mut w = DatasetWriter::create(path).unwrap();
    for (e, hand) in ["leap", "leap", "ability"].iter().enumerate() {
        w.begin_episode(EpisodeInfo {
            hand: hand.to_string(),
            task: if e < 2 { Task::Pushing } else { Task::Reshaping },
            domain: Domain::Sim,
            joint_names: vec!["a".into(), "b".into()],
            n_hand: 4,
            n_object: 6,
            object_correspondence: true,
            step_dt: 0.1,
            seed: e as u64,
            params: serde_json::json!({}),
        })
        .unwrap();
        for t in 0..5 {
            let s = t as f32 * 0.01;
            let hand: Vec<[f32; 3]> = (0..4).map(|i| [s, i as f32 * 0.01, 0.05]).collect();
            let object: Vec<[f32; 3]> = (0..6).map(|i| [i as f32 * 0.01 + s, 0.0, 0.0]).collect();
            let pa = vec![[0.01, 0.0, 0.0]; 4];
            w.write_step(&StepRecord {
                hand: &hand,
                object: &object,
                q: &[s, 0.0],
                u: &[0.01, 0.0],
                particle_action: &pa,
                object_pose: None,
            })
            .unwrap();
        }
        w.end_episode().unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn inspect_lists_runs_and_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("d.mcap");
    write_dataset(&file);
    let o = dexwm(&["inspect", file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("3 episodes"), "{t}");
    assert!(
        t.lines().any(|l| l.starts_with("leap") && l.contains("pushing") && l.split_whitespace().nth(3) == Some("2")),
        "{t}"
    );
    let o = dexwm(&["inspect", "--json", file.to_str().unwrap()]);
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["episodes"].as_array().unwrap().len(), 3);
    assert_eq!(doc["episodes"][2]["info"]["task"], "reshaping");
    assert_eq!(doc["episodes"][1]["steps"], 5);
}

#[test]
fn export_writes_the_requested_state() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("d.mcap");
    write_dataset(&file);
    let out = dir.path().join("s.ply");
    let o =
        dexwm(&["export", file.to_str().unwrap(), "--episode", "1", "--step", "-1", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let cloud = read_ply(&out).unwrap();
    assert_eq!(cloud.points.len(), 6);
    assert_eq!(cloud.points[0], [0.04, 0.0, 0.0]);
    let o = dexwm(&["export", file.to_str().unwrap(), "--which", "both", "--ascii", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let cloud = read_ply(&out).unwrap();
    assert_eq!(cloud.points.len(), 10);
    assert_eq!(cloud.property("group").unwrap().iter().sum::<f32>(), 4.0);
    let o = dexwm(&["export", file.to_str().unwrap(), "--step", "5", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("step 5 is out of range"), "{}", text(&o));
}

#[test]
fn render_writes_a_png() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("d.mcap");
    write_dataset(&file);
    let out = dir.path().join("e.png");
    let o =
        dexwm(&["render", file.to_str().unwrap(), "--episode", "2", "--out", out.to_str().unwrap(), "--width", "400"]);
    assert!(o.status.success(), "{}", text(&o));
    let png = std::fs::read(&out).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // IHDR holds width and height, big-endian, at bytes 16..24.
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 400);
    assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 200);
}

#[test]
fn bad_files_give_an_error_and_exit_code_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let garbage = dir.path().join("garbage.mcap");
    std::fs::write(&garbage, b"\x89MCAP0\r\n\xff\xff\xff").unwrap();
    for args in [
        vec!["inspect", garbage.to_str().unwrap()],
        vec!["inspect", "/nonexistent/x.mcap"],
        vec!["render", garbage.to_str().unwrap(), "--out", "/tmp/never.png"],
    ] {
        let o = dexwm(&args);
        let t = text(&o);
        // A file with no complete episode is readable (empty) or refused; never a panic.
        assert!(!t.contains("panicked"), "{t}");
        if !o.status.success() {
            assert!(t.starts_with("dexwm: error: "), "{t}");
        }
    }
    let o = dexwm(&["inspect", "/nonexistent/x.mcap"]);
    assert!(!o.status.success() && text(&o).contains("/nonexistent/x.mcap"));
    let o = dexwm(&["render", garbage.to_str().unwrap(), "--out", "/tmp/never.png"]);
    assert!(!o.status.success() && text(&o).contains("no episode 0"), "{}", text(&o));
}

/// Ray distance to a 3 cm sphere resting on the table, or to the table.
fn sphere_on_table(o: [f64; 3], d: [f64; 3]) -> Option<f64> {
    let oc = [o[0], o[1], o[2] - 0.03];
    let b = oc[0] * d[0] + oc[1] * d[1] + oc[2] * d[2];
    let disc = b * b - (oc.iter().map(|v| v * v).sum::<f64>() - 0.03f64.powi(2));
    let sphere = (disc >= 0.0).then(|| -b - disc.sqrt());
    let table = (d[2] < 0.0).then(|| -o[2] / d[2]);
    match (sphere, table) {
        (Some(a), Some(t)) => Some(a.min(t)),
        (a, t) => a.or(t),
    }
}

/// Three cameras around the origin, 30 cm out and 20 cm up.
fn three_cameras() -> Vec<dexwm_data::perception::Camera> {
    (0..3)
        .map(|i| {
            let a = i as f64 * 2.1;
            dexwm_data::perception::look_at(
                &format!("c{i}"),
                [0.3 * a.cos(), 0.3 * a.sin(), 0.2],
                [0.0, 0.0, 0.02],
                128,
                96,
                120.0,
                0.0001,
            )
        })
        .collect()
}

#[test]
fn perceive_turns_depth_frames_into_particles_on_the_surface() {
    use dexwm_data::perception::{render_depth, write_depth_png};
    let dir = tempfile::tempdir().unwrap();
    // A 3 cm sphere on the table, seen by three cameras.
    let (hit, cams) = (sphere_on_table, three_cameras());
    for c in &cams {
        write_depth_png(dir.path().join(format!("{}.png", c.name)), &render_depth(c, &hit)).unwrap();
    }
    let cams_json = dir.path().join("cams.json");
    std::fs::write(&cams_json, serde_json::to_string(&cams).unwrap()).unwrap();
    let out = dir.path().join("obj.ply");
    let o = dexwm(&[
        "perceive",
        "--frames",
        dir.path().to_str().unwrap(),
        "--cameras",
        cams_json.to_str().unwrap(),
        "--n",
        "200",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("camera c2"), "{}", text(&o));
    let cloud = dexwm_data::read_ply(&out).unwrap();
    assert_eq!(cloud.points.len(), 200);
    for p in &cloud.points {
        let r = (p[0].powi(2) + p[1].powi(2) + (p[2] - 0.03).powi(2)).sqrt();
        assert!((r - 0.03).abs() < 1e-3, "{p:?} is {r} from the centre");
    }
    let o = dexwm(&["perceive", "--frames", "nowhere", "--cameras", "nope.json", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("nope.json"), "{}", text(&o));
}

#[test]
fn a_human_demonstration_imports_with_actions_equal_to_vertex_displacements() {
    use dexwm_data::perception::{render_depth, write_depth_png};
    let dir = tempfile::tempdir().unwrap();
    let (meshes, frames) = (dir.path().join("meshes"), dir.path().join("frames"));
    std::fs::create_dir_all(&meshes).unwrap();
    // A "hand": a 4 x 4 x 2 grid of vertices 10 cm above the table, moving and bending over three frames.
    let verts = |t: usize| -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                for k in 0..2 {
                    let x = -0.03 + 0.02 * i as f64 + 0.005 * t as f64;
                    v.push([x, -0.03 + 0.02 * j as f64, 0.1 + 0.01 * k as f64 - 0.002 * (t * i) as f64]);
                }
            }
        }
        v
    };
    for t in 0..3 {
        let mut obj = String::new();
        for p in verts(t) {
            obj += &format!("v {} {} {}\n", p[0], p[1], p[2]);
        }
        obj += "f 1 2 3\nf 2 3 4\n";
        std::fs::write(meshes.join(format!("frame{t:03}.obj")), obj).unwrap();
    }
    // The object: a 3 cm sphere on the table, seen by three cameras in every frame.
    let (hit, cams) = (sphere_on_table, three_cameras());
    for t in 0..3 {
        let f = frames.join(format!("{t:03}"));
        std::fs::create_dir_all(&f).unwrap();
        for c in &cams {
            write_depth_png(f.join(format!("{}.png", c.name)), &render_depth(c, &hit)).unwrap();
        }
    }
    let cams_json = dir.path().join("cams.json");
    std::fs::write(&cams_json, serde_json::to_string(&cams).unwrap()).unwrap();
    let out = dir.path().join("human.mcap");
    let args = |meshes: &Path| {
        vec![
            "import".to_string(),
            "human".into(),
            "--hand-meshes".into(),
            meshes.to_str().unwrap().into(),
            "--frames".into(),
            frames.to_str().unwrap().into(),
            "--cameras".into(),
            cams_json.to_str().unwrap().into(),
            "--n-hand".into(),
            "12".into(),
            "--n-object".into(),
            "150".into(),
            "--out".into(),
            out.to_str().unwrap().into(),
        ]
    };
    let run = |a: Vec<String>| dexwm(&a.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    let o = run(args(&meshes));
    assert!(o.status.success(), "{}", text(&o));
    let r = dexwm_data::DatasetReader::open(&out).unwrap();
    let e = r.episode(0).unwrap();
    assert_eq!((e.info.domain, e.info.object_correspondence, e.info.hand.as_str()), (Domain::Real, false, "human"));
    let chosen: Vec<usize> = serde_json::from_value(e.info.params["hand_vertices"].clone()).unwrap();
    assert_eq!(chosen.len(), 12);
    for t in 0..3 {
        let hand = e.hand.points(t).unwrap();
        for (p, &i) in hand.iter().zip(&chosen) {
            let v = verts(t)[i];
            assert!((0..3).all(|k| (p[k] as f64 - v[k]).abs() < 1e-6));
        }
        if t < 2 {
            let action = e.particle_action.points(t).unwrap();
            for (a, &i) in action.iter().zip(&chosen) {
                let (v0, v1) = (verts(t)[i], verts(t + 1)[i]);
                assert!((0..3).all(|k| (a[k] as f64 - (v1[k] - v0[k])).abs() < 1e-6), "{a:?}");
            }
        }
        assert_eq!(e.object.points(t).unwrap().len(), 150);
    }
    // Two meshes for three frames: refused with both counts.
    std::fs::remove_file(meshes.join("frame002.obj")).unwrap();
    let o = run(args(&meshes));
    assert!(
        !o.status.success() && text(&o).contains("3 frame folders") && text(&o).contains("2 hand meshes"),
        "{}",
        text(&o)
    );
}
