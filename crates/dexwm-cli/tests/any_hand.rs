//! A hand that is none of the built-in ones, generated here (four fingers,
//! other link lengths than any built-in hand), from the CLI alone: data is
//! collected with it, a reachable target is made with it, and planning with
//! the simulator as the model ends closer to that target than it started.
#![allow(clippy::unwrap_used)]

use std::path::Path;

mod common;
use common::{dexwm, text};

/// A palm of `palm` m, three fingers along +x and a thumb under the palm, each
/// finger two links of `lengths` m; boxes only.
fn quad_hand(palm: f64, lengths: [f64; 2]) -> (String, String) {
    let box_link = |name: &str, len: f64| {
        format!(
            r#"<link name="{name}"><collision><origin xyz="{} 0 0"/><geometry><box size="{len} 0.013 0.011"/></geometry></collision></link>"#,
            len / 2.0
        )
    };
    let revolute = |name: &str, parent: &str, child: &str, xyz: String, rpy: &str| {
        format!(
            r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="0 1 0"/><limit lower="0" upper="1.4" effort="1" velocity="2"/></joint>"#
        )
    };
    let mut urdf = format!(
        r#"<robot name="quad"><link name="palm"><collision><geometry><box size="{palm} {palm} 0.014"/></geometry></collision></link>"#
    );
    let fingers = [("index", palm / 3.0), ("middle", 0.0), ("ring", -palm / 3.0), ("thumb", 0.0)];
    for (finger, y) in fingers {
        let (x, z, rpy) = if finger == "thumb" { (-palm / 2.0, -0.008, "0 0.6 0") } else { (palm / 2.0, 0.0, "0 0 0") };
        urdf += &box_link(&format!("{finger}_proximal"), lengths[0]);
        urdf += &box_link(&format!("{finger}_distal"), lengths[1]);
        urdf += &format!(r#"<link name="{finger}_tip"/>"#);
        let base = format!("{x} {y} {z}");
        urdf += &revolute(&format!("{finger}_flex"), "palm", &format!("{finger}_proximal"), base, rpy);
        let mid = format!("{} 0 0", lengths[0]);
        urdf += &revolute(
            &format!("{finger}_curl"),
            &format!("{finger}_proximal"),
            &format!("{finger}_distal"),
            mid,
            "0 0 0",
        );
        urdf += &format!(
            r#"<joint name="{finger}_tip_fixed" type="fixed"><parent link="{finger}_distal"/><child link="{finger}_tip"/><origin xyz="{} 0 0"/></joint>"#,
            lengths[1]
        );
    }
    urdf += "</robot>";
    let mut spec = String::from("name = \"quad\"\npalm = \"palm\"\nactuated = [");
    let joints: Vec<String> =
        fingers.iter().flat_map(|(f, _)| [format!("\"{f}_flex\""), format!("\"{f}_curl\"")]).collect();
    spec += &joints.join(", ");
    spec += "]\n\n[mount]\nxyz = [0.0, 0.0, 0.0]\nactuated = [\"x\", \"y\", \"z\", \"yaw\"]\n";
    for (f, _) in fingers {
        spec += &format!("\n[[fingers]]\nname = \"{f}\"\njoints = [\"{f}_flex\", \"{f}_curl\"]\ntip = \"{f}_tip\"\n");
    }
    (urdf, spec)
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_generated_hand_collects_and_plans_closer_to_a_target_it_can_reach() {
    let dir = tempfile::tempdir().unwrap();
    let (urdf, spec) = quad_hand(0.07, [0.05, 0.035]);
    let (urdf_path, spec_path) = (dir.path().join("quad.urdf"), dir.path().join("quad.toml"));
    std::fs::write(&urdf_path, urdf).unwrap();
    std::fs::write(&spec_path, spec).unwrap();
    let hand = ["--urdf", urdf_path.to_str().unwrap(), "--hand-spec", spec_path.to_str().unwrap()];

    // Every skill (the paper's three and the finger stroke) has what it needs.
    let ply = dir.path().join("quad.ply");
    let o = dexwm(&[&["hand", "show"], &hand[..], &["--out", ply.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(String::from_utf8_lossy(&o.stdout).matches(" ready: ").count(), 4, "{}", text(&o));

    // Data.
    let data = dir.path().join("quad.mcap");
    let collect = [&["collect"], &hand[..], &["--task", "reshaping", "--episodes", "2", "--steps", "8", "--quiet"]];
    let o = dexwm(&[&collect.concat()[..], &["--out", data.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", text(&o));
    let r = dexwm_data::DatasetReader::open(&data).unwrap();
    assert_eq!(r.episodes().len(), 2);
    assert_eq!(r.episodes()[0].info.hand, "quad");

    // A target this hand reaches: a press of its palm, off the clay's centre.
    let script = dir.path().join("targets.toml");
    std::fs::write(
        &script,
        "[[target]]\nname = \"quad_press\"\nhand = \"quad\"\nurdf = \"quad.urdf\"\nhand_spec = \"quad.toml\"\nsteps = 8\n\
         [[target.skills]]\nskill = \"palm_press\"\nyaw0 = 0.3\nyaw = 0.2\nclose = 0.0\ndepth = 0.035\n\
         offset = [0.012, 0.005]\nclearance = 0.002\n",
    )
    .unwrap();
    let o = dexwm(&[
        "target",
        "reachable",
        "--script",
        script.to_str().unwrap(),
        "--out-dir",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));

    // Known dynamics: the planner's own simulator, a small budget over presses (the
    // target's skill: this test is about the hand, not the search), no early success
    // (a press changes CD + EMD by less than the paper's threshold), and any predicted
    // gain carried out (with known dynamics the prediction is the outcome).
    let config = dir.path().join("loop.toml");
    std::fs::write(
        &config,
        "max_skills = 1\nsuccess_threshold = 0.0\npatience = 1\nmin_improvement = 0.0\n[planner]\nsamples = 12\niterations = 2\n\
         [planner.space]\nskills = [\"palm_press\"]\noffset = 0.015\n",
    )
    .unwrap();
    let out = dir.path().join("run");
    let target = dir.path().join("quad_press.ply");
    let plan = [&["plan"], &hand[..], &["--target", target.to_str().unwrap(), "--dynamics", "simulator"]];
    let budget = ["--config", config.to_str().unwrap(), "--quiet", "--out", out.to_str().unwrap()];
    let o = dexwm(&[&plan.concat()[..], &budget[..]].concat());
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&out);
    assert_eq!(s["hand"], "quad");
    let (start, end) = (s["start"]["total"].as_f64().unwrap(), s["end"]["total"].as_f64().unwrap());
    assert!(end < start - 0.0002, "CD+EMD {start} -> {end}: {}", text(&o));
    assert!(s["updates"][0]["executed"][0]["touched"] == true, "{s}");
}
