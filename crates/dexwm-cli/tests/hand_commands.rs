//! `dexwm hands` and `dexwm hand show`.
#![allow(clippy::unwrap_used)]

use dexwm_data::read_ply;

mod common;
use common::{dexwm, text};

#[test]
fn hands_lists_all_seven_with_dof() {
    let o = dexwm(&["hands", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let dof: Vec<(String, u64)> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|h| (h["name"].as_str().unwrap().to_string(), h["dof"].as_u64().unwrap()))
        .collect();
    let expected = [
        ("ability", 6),
        ("allegro", 16),
        ("xhand", 12),
        ("leap", 16),
        ("shadow", 24),
        ("shadow-noforearm", 22),
        ("human", 20),
    ];
    assert_eq!(dof, expected.map(|(n, d)| (n.to_string(), d)));
    assert_eq!(v[3]["joints"][4]["name"], "0", "LEAP joints are its Dynamixel IDs, after the 4 mount coordinates");
    let o = dexwm(&["hands"]);
    assert!(text(&o).lines().any(|l| l.starts_with("shadow-noforearm") && l.contains("22")));
}

#[test]
fn hand_show_writes_particles_and_a_scene() {
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("leap.ply");
    let mcap = dir.path().join("leap.mcap");
    let o = dexwm(&[
        "hand",
        "show",
        "--hand",
        "leap",
        "--q",
        "1=0.5",
        "--q",
        "mount_z=0.3",
        "--out",
        ply.to_str().unwrap(),
        "--mcap",
        mcap.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("1=0.5000") && text(&o).contains("mount_z=0.3000"));
    let cloud = read_ply(&ply).unwrap();
    assert_eq!(cloud.points.len(), 200);
    assert!(cloud.property("link").is_some());
    assert!(cloud.points.iter().all(|p| p[2] < 0.35 && p[2] > 0.15), "the hand hangs at the wrist height");
    assert!(std::fs::metadata(&mcap).unwrap().len() > 1000);

    let o = dexwm(&["hand", "show", "--hand", "leap", "--random", "--particles", "50", "--out", ply.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read_ply(&ply).unwrap().points.len(), 50);
}

/// `hand show` says what each skill needs of a hand, and what is missing; a URDF
/// that ROS reads but urdf-rs would refuse loads with a warning.
#[test]
fn hand_show_lists_what_each_skill_needs_and_repairs_urdfs_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("x.ply");
    let o = dexwm(&["hand", "show", "--hand", "ability", "--out", ply.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(out.contains("fingers_pinch  ready: index (index_q1; tip index_tip), thumb"), "{out}");
    assert!(out.contains("palm_press     ready: the palm"), "{out}");
    // One finger, no spec: no finger groups; a <limit> without velocity; the parent "world" undefined.
    let urdf = dir.path().join("one.urdf");
    std::fs::write(
        &urdf,
        r#"<robot name="one">
  <link name="palm"><collision><geometry><box size="0.08 0.08 0.02"/></geometry></collision></link>
  <link name="f"><collision><geometry><box size="0.02 0.02 0.05"/></geometry></collision></link>
  <joint name="w" type="fixed"><parent link="world"/><child link="palm"/></joint>
  <joint name="j" type="revolute"><parent link="palm"/><child link="f"/><axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1"/></joint>
</robot>"#,
    )
    .unwrap();
    let o = dexwm(&["hand", "show", "--urdf", urdf.to_str().unwrap(), "--out", ply.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(err.contains("warning") && err.contains("joint \"j\": <limit> has no velocity"), "{err}");
    assert!(err.contains("link \"world\" is a joint's parent but is not defined"), "{err}");
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(out.contains("thumb_pinch    needs the thumb finger group"), "{out}");
    assert!(out.contains("palm_press     ready"), "{out}");
}

#[test]
fn hand_show_refuses_bad_input_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("x.ply");
    for (args, expected) in [
        (vec!["hand", "show", "--hand", "leap", "--q", "3=9", "--out"], "joint 3 = 9 is outside its limits"),
        (vec!["hand", "show", "--hand", "leap", "--q", "wrist=1", "--out"], "has no joint \"wrist\""),
        (vec!["hand", "show", "--hand", "gripper", "--out"], "unknown hand \"gripper\""),
        (vec!["hand", "show", "--urdf", "/nonexistent/h.urdf", "--out"], "/nonexistent/h.urdf"),
    ] {
        let mut args = args;
        args.push(ply.to_str().unwrap());
        let o = dexwm(&args);
        let t = text(&o);
        assert!(!o.status.success() && t.contains(expected) && !t.contains("panicked"), "{t}");
    }
}

#[test]
fn hand_show_works_for_any_vendor_urdf_without_a_spec() {
    let shared = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/hands");
    if !shared.is_dir() {
        eprintln!("skipped: ../shared/hands is absent");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("x.ply");
    let urdf = shared.join("xhand/xhand_right.urdf");
    let o = dexwm(&["hand", "show", "--urdf", urdf.to_str().unwrap(), "--random", "--out", ply.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read_ply(&ply).unwrap().points.len(), 200);
}
