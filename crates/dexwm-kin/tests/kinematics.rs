//! Properties of forward kinematics and particles, on built-in hands and
//! small hand-written URDFs.
#![allow(clippy::unwrap_used)]

use dexwm_kin::{
    BUILTIN_HANDS, Hand, HandSpec, KinError, KinematicModel, MeshResolver, ParticleSet, builtin_hand,
    farthest_point_sampling,
};
use nalgebra::{Isometry3, Point3};
use rand::{RngExt, SeedableRng};
use std::path::Path;

fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

/// A random configuration within the limits (mount coordinates within ±0.1 m / ±π).
fn random_q(hand: &Hand, r: &mut impl rand::Rng) -> Vec<f64> {
    let rest = hand.rest_q();
    (0..hand.dof())
        .map(|i| {
            let (lo, hi) = (hand.lower()[i], hand.upper()[i]);
            if lo.is_finite() && hi.is_finite() { r.random_range(lo..=hi) } else { rest[i] + r.random_range(-0.1..0.1) }
        })
        .collect()
}

#[test]
fn builtin_hands_load_with_expected_dof() {
    let expected = [
        ("ability", 6),
        ("allegro", 16),
        ("xhand", 12),
        ("leap", 16),
        ("shadow", 24),
        ("shadow-noforearm", 22),
        ("human", 20),
    ];
    assert_eq!(BUILTIN_HANDS.len(), expected.len());
    for (name, dof) in expected {
        let hand = builtin_hand(name).unwrap();
        assert_eq!(hand.dof() - hand.mount_dof(), dof, "{name}");
        assert_eq!(&hand.joint_names()[..4], ["mount_x", "mount_y", "mount_z", "mount_yaw"]);
        let set = ParticleSet::sample(&hand, hand.spec().particles.reshaping).unwrap();
        assert_eq!(set.len(), 200);
        assert_eq!(ParticleSet::sample(&hand, hand.spec().particles.pushing).unwrap().len(), 50);
        assert_eq!(ParticleSet::sample(&hand, 200).unwrap(), set, "{name}: sampling must be deterministic");
        // Palm down: at rest every particle is below the wrist and the hand is not upside down.
        let x = hand.particles(&set, &hand.rest_q()).unwrap();
        let wrist_z = hand.rest_q()[2] as f32;
        assert!(x.iter().all(|p| p[2] < wrist_z + 0.08), "{name}");
    }
    let err = builtin_hand("robotiq").unwrap_err();
    assert!(matches!(err, KinError::UnknownHand { .. }) && err.to_string().contains("leap"), "{err}");
}

#[test]
fn particle_action_is_the_displacement_field() {
    for name in BUILTIN_HANDS {
        let hand = builtin_hand(name).unwrap();
        let set = ParticleSet::sample(&hand, 200).unwrap();
        let mut r = rng(7);
        for _ in 0..20 {
            let q = random_q(&hand, &mut r);
            // Small steps that stay inside the limits, so no clamping is involved.
            let u: Vec<f64> = q
                .iter()
                .enumerate()
                .map(|(i, &v)| {
                    let step = r.random_range(-0.05..0.05);
                    (v + step).clamp(hand.lower()[i], hand.upper()[i]) - v
                })
                .collect();
            let x0 = hand.particles(&set, &q).unwrap();
            let a = hand.particle_action(&set, &q, &u).unwrap();
            let next: Vec<f64> = q.iter().zip(&u).map(|(a, b)| a + b).collect();
            let x1 = hand.particles(&set, &next).unwrap();
            for i in 0..set.len() {
                for k in 0..3 {
                    assert!((x0[i][k] + a[i][k] - x1[i][k]).abs() < 2e-6, "{name}: particle {i}");
                }
            }
        }
    }
}

#[test]
fn particles_keep_their_distance_to_their_link() {
    let hand = builtin_hand("shadow").unwrap();
    let set = ParticleSet::sample(&hand, 200).unwrap();
    let mut r = rng(3);
    let reference = hand.link_poses(&hand.rest_q()).unwrap();
    let dist = |poses: &[Isometry3<f64>], x: &[[f32; 3]]| -> Vec<f64> {
        set.links()
            .iter()
            .zip(x)
            .map(|(&l, p)| {
                (Point3::new(p[0] as f64, p[1] as f64, p[2] as f64) - Point3::from(poses[l].translation.vector)).norm()
            })
            .collect()
    };
    let d0 = dist(&reference, &hand.particles(&set, &hand.rest_q()).unwrap());
    for _ in 0..50 {
        let q = random_q(&hand, &mut r);
        let d = dist(&hand.link_poses(&q).unwrap(), &hand.particles(&set, &q).unwrap());
        for (a, b) in d0.iter().zip(&d) {
            assert!((a - b).abs() < 1e-6);
        }
    }
}

#[test]
fn batch_equals_one_by_one_bit_for_bit() {
    let hand = builtin_hand("leap").unwrap();
    let set = ParticleSet::sample(&hand, 200).unwrap();
    let mut r = rng(11);
    let qs: Vec<Vec<f64>> = (0..37).map(|_| random_q(&hand, &mut r)).collect();
    let flat: Vec<f64> = qs.concat();
    let mut out = vec![[0.0f32; 3]; 37 * 200];
    hand.particles_batch(&set, &flat, &mut out).unwrap();
    for (b, q) in qs.iter().enumerate() {
        let one = hand.particles(&set, q).unwrap();
        let bits = |v: &[[f32; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&out[b * 200..(b + 1) * 200]), bits(&one), "row {b}");
    }
    let err = hand.particles_batch(&set, &flat[..flat.len() - 1], &mut out).unwrap_err();
    assert!(matches!(err, KinError::WrongDof { .. }), "{err}");
}

#[test]
fn limits_clamp_nan_refused_and_wrong_length_named() {
    let hand = builtin_hand("allegro").unwrap();
    let set = ParticleSet::sample(&hand, 50).unwrap();
    let mut q = hand.rest_q();
    let j = hand.q_index("joint_1.0").unwrap();
    q[j] = 5.0;
    let clamped = hand.clamp(&q);
    assert_eq!(clamped[j], hand.upper()[j]);
    assert_eq!(hand.particles(&set, &q).unwrap(), hand.particles(&set, &clamped).unwrap());
    let err = hand.check_limits(&q).unwrap_err();
    assert!(err.to_string().contains("joint_1.0 = 5 is outside its limits"), "{err}");
    q[j] = f64::NAN;
    let err = hand.particles(&set, &q).unwrap_err();
    assert!(matches!(err, KinError::NonFinite { .. }) && err.to_string().contains("joint_1.0"), "{err}");
    let err = hand.particles(&set, &q[..3]).unwrap_err();
    assert!(err.to_string().contains("has 3 values, expected 20"), "{err}");
}

#[test]
fn mimic_joints_follow_multiplier_and_offset() {
    let hand = builtin_hand("ability").unwrap();
    let m = hand.model();
    let (q1, q2) = (m.joint_index("index_q1").unwrap(), m.joint_index("index_q2").unwrap());
    assert!(m.joints()[q2].mimic.is_some() && m.joints()[q1].mimic.is_none());
    let independent: Vec<f64> = m.independent_joints().iter().map(|&k| if k == q1 { 0.8 } else { 0.0 }).collect();
    let mut values = vec![0.0; m.joints().len()];
    m.joint_values(&independent, &mut values);
    assert!((values[q2] - 1.05851325 * 0.8).abs() < 1e-12);

    let urdf = r#"<robot name="m"><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/><mimic joint="j1" multiplier="2" offset="0.1"/></joint>
      <joint name="j3" type="revolute"><parent link="c"/><child link="d"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/><mimic joint="j2" multiplier="-1" offset="0.2"/></joint>
    </robot>"#;
    let m = KinematicModel::from_urdf_str(urdf, Path::new("m.urdf"), Path::new("."), &MeshResolver::default()).unwrap();
    assert_eq!(m.independent_joints().len(), 1);
    let mut values = vec![0.0; 3];
    m.joint_values(&[0.5], &mut values);
    // A mimic of a mimic resolves to the source: j3 = -(2 j1 + 0.1) + 0.2.
    assert!((values[1] - 1.1).abs() < 1e-12 && (values[2] - (-1.1 + 0.2)).abs() < 1e-12, "{values:?}");
}

#[test]
fn two_joint_chain_matches_the_hand_computed_pose() {
    // Shoulder at the origin about z, a 0.3 m link along x, elbow about z, a 0.2 m link to the tip.
    let urdf = r#"<robot name="arm">
      <link name="tip"/><link name="upper"/><link name="base"/><link name="fore"/>
      <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="0.3 0 0"/><axis xyz="0 0 -1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="tool" type="fixed"><parent link="fore"/><child link="tip"/><origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0 0 0"/></joint>
    </robot>"#;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("arm.urdf");
    std::fs::write(&path, urdf).unwrap();
    let hand = Hand::from_files(&path, None, &MeshResolver::default()).unwrap();
    assert_eq!(hand.model().root(), hand.model().link_index("base").unwrap(), "the root is not the first <link>");
    let mut q = hand.rest_q();
    let (a, b) = (0.7, 0.4);
    q[hand.q_index("shoulder").unwrap()] = a;
    q[hand.q_index("elbow").unwrap()] = b;
    // Put the mount at the origin so the hand frame is the world frame.
    q[..3].copy_from_slice(&[0.0, 0.0, 0.0]);
    let poses = hand.link_poses(&q).unwrap();
    let tip = poses[hand.model().link_index("tip").unwrap()].translation.vector;
    // The elbow axis is -z, so it subtracts its angle.
    let expected = [0.3 * a.cos() + 0.2 * (a - b).cos(), 0.3 * a.sin() + 0.2 * (a - b).sin(), 0.0];
    for k in 0..3 {
        assert!((tip[k] - expected[k]).abs() < 1e-12, "{tip:?} vs {expected:?}");
    }
}

fn urdf_error(text: &str) -> String {
    KinematicModel::from_urdf_str(text, Path::new("bad.urdf"), Path::new("."), &MeshResolver::default())
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_urdfs_are_refused_with_file_and_element() {
    let link = |n: &str| format!("<link name=\"{n}\"/>");
    let joint = |n: &str, p: &str, c: &str, extra: &str| {
        format!(
            "<joint name=\"{n}\" type=\"revolute\"><parent link=\"{p}\"/><child link=\"{c}\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/>{extra}</joint>"
        )
    };
    let robot = |body: String| format!("<robot name=\"r\">{body}</robot>");
    let cases = [
        (robot(format!("{}{}{}", link("a"), link("b"), joint("j", "a", "missing", ""))), "joint \"j\": child link \"missing\" does not exist"),
        (robot(format!("{}{}{}", link("a"), link("b"), joint("j", "nope", "b", ""))), "joint \"j\": parent link \"nope\" does not exist"),
        (robot(format!("{}{}{}{}", link("a"), link("b"), joint("j1", "a", "b", ""), joint("j2", "b", "a", ""))), "no root link"),
        (robot(format!("{}{}{}", link("a"), link("b"), "<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 0\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>")), "axis [0.0, 0.0, 0.0] is zero"),
        (robot(format!("{}{}{}", link("a"), link("b"), "<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><limit lower=\"nan\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>")), "limit is NaN"),
        (robot(format!("{}{}{}", link("a"), link("b"), "<joint name=\"j\" type=\"planar\"><parent link=\"a\"/><child link=\"b\"/></joint>")), "joint \"j\": joint type Planar is not supported"),
        (robot(format!("{}{}", link("a"), link("a"))), "link \"a\": is defined twice"),
        (robot(format!("{}{}{}", link("a"), link("b"), joint("j", "a", "b", "<mimic joint=\"ghost\"/>"))), "mimics joint \"ghost\", which does not exist"),
        (robot(format!("{}{}{}", link("a"), link("c"), link("b"))), "several root links"),
        ("<robot name=\"r\"><link name=\"a\"><visual><geometry><mesh filename=\"nowhere/m.stl\"/></geometry></visual></link></robot>".to_string(), "nowhere/m.stl: file not found"),
    ];
    for (text, expected) in cases {
        let e = urdf_error(&text);
        assert!(e.starts_with("bad.urdf: ") && e.contains(expected), "expected {expected:?} in {e:?}");
    }
    // Truncated XML and an unknown joint type are reported by the parser, still naming the file.
    let e = urdf_error("<robot name=\"r\"><link name=\"a\"/><joint name=\"j\" type=\"revolute\"><parent");
    assert!(e.starts_with("bad.urdf: invalid URDF"), "{e}");
    let e = urdf_error(&robot(format!(
        "{}{}{}",
        link("a"),
        link("b"),
        "<joint name=\"j\" type=\"hinge\"><parent link=\"a\"/><child link=\"b\"/></joint>"
    )));
    assert!(e.starts_with("bad.urdf: invalid URDF") && e.contains("hinge"), "{e}");
}

/// Writes a binary STL of one triangle (upper-case extension) and an OBJ quad with a missing .mtl.
fn write_meshes(dir: &Path) {
    let mut stl = vec![0u8; 80];
    stl.extend_from_slice(&1u32.to_le_bytes());
    for v in [[0.0f32, 0.0, 1.0], [0.0, 0.0, 0.0], [1000.0, 0.0, 0.0], [0.0, 1000.0, 0.0]] {
        for c in v {
            stl.extend_from_slice(&c.to_le_bytes());
        }
    }
    stl.extend_from_slice(&[0, 0]);
    std::fs::create_dir_all(dir.join("pkg/meshes")).unwrap();
    std::fs::write(dir.join("pkg/meshes/TRI.STL"), stl).unwrap();
    std::fs::write(
        dir.join("quad.obj"),
        "mtllib quad.mtl\nv 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0\nusemtl none\nf 1 2 3 4\n",
    )
    .unwrap();
    // Two objects whose faces index differently (v//vn, then v/vt/vn), as vendor meshes do.
    std::fs::write(
        dir.join("mixed.obj"),
        "o a\nv 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n\
         o b\nv 0 0 0.1\nv 0.1 0 0.1\nv 0 0.1 0.1\nvt 0 0\nf 4/1/1 5/1/1 6/1/1\n",
    )
    .unwrap();
    // COLLADA in millimetres: the same triangle as the STL, 1000 mm legs.
    std::fs::write(dir.join("tri.dae"), COLLADA_TRIANGLE).unwrap();
}

const COLLADA_TRIANGLE: &str = r##"<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="millimeter" meter="0.001"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries>
    <geometry id="tri" name="tri"><mesh>
      <source id="tri-pos">
        <float_array id="tri-pos-array" count="9">0 0 0 1000 0 0 0 1000 0</float_array>
        <technique_common><accessor source="#tri-pos-array" count="3" stride="3">
          <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
        </accessor></technique_common>
      </source>
      <vertices id="tri-vtx"><input semantic="POSITION" source="#tri-pos"/></vertices>
      <triangles count="1"><input semantic="VERTEX" source="#tri-vtx" offset="0"/><p>0 1 2</p></triangles>
    </mesh></geometry>
  </library_geometries>
  <library_visual_scenes><visual_scene id="s"><node id="n"><instance_geometry url="#tri"/></node></visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>
"##;

#[test]
fn meshes_resolve_relative_and_package_paths_with_scale() {
    let dir = tempfile::tempdir().unwrap();
    write_meshes(dir.path());
    let urdf = r#"<robot name="m"><link name="a">
        <collision><geometry><mesh filename="package://pkg/meshes/TRI.STL" scale="0.001 0.001 0.001"/></geometry></collision>
        <collision><origin xyz="0 0 1"/><geometry><mesh filename="quad.obj"/></geometry></collision>
        <collision><geometry><mesh filename="mixed.obj"/></geometry></collision>
        <collision><geometry><mesh filename="tri.dae"/></geometry></collision>
      </link></robot>"#;
    let path = dir.path().join("m.urdf");
    std::fs::write(&path, urdf).unwrap();
    let resolver = MeshResolver { package_paths: vec![dir.path().to_path_buf()], ..Default::default() };
    let m = KinematicModel::from_urdf_file(&path, &resolver).unwrap();
    let shapes = &m.links()[0].shapes;
    assert_eq!(shapes.len(), 4);
    let tri = shapes[0].surface();
    assert!((tri.area() - 0.5).abs() < 1e-9, "1000 mm triangle scaled to 1 m legs: area {}", tri.area());
    let quad = shapes[1].surface();
    assert_eq!(quad.triangles.len(), 2);
    assert!((quad.area() - 0.01).abs() < 1e-9 && quad.vertices.iter().all(|v| (v.z - 1.0).abs() < 1e-12));
    let mixed = shapes[2].surface();
    assert_eq!(mixed.triangles.len(), 2);
    assert!((mixed.area() - 0.01).abs() < 1e-9, "two 0.1 m right triangles: {}", mixed.area());
    let dae = shapes[3].surface();
    assert!((dae.area() - 0.5).abs() < 1e-6, "COLLADA's millimetres applied: area {}", dae.area());
    // Hostile COLLADA is an error, not a crash: a count past the file's size, an index past the vertices.
    for (edit, expected) in [
        (("count=\"9\"", "count=\"4294967295\""), "promises 4294967295 items"),
        (("<p>0 1 2</p>", "<p>0 1 7</p>"), "malformed"),
    ] {
        std::fs::write(dir.path().join("bad.dae"), COLLADA_TRIANGLE.replace(edit.0, edit.1)).unwrap();
        let e = dexwm_kin::load_mesh(&dir.path().join("bad.dae"), [1.0; 3]).unwrap_err().to_string();
        assert!(e.contains("bad.dae") && e.contains(expected), "{e}");
    }
    // Without the search path the package resolves from the URDF's folder.
    assert!(KinematicModel::from_urdf_file(&path, &MeshResolver::default()).is_ok());
    let missing = urdf.replace("package://pkg", "package://other");
    std::fs::write(&path, missing).unwrap();
    let e = KinematicModel::from_urdf_file(&path, &resolver).unwrap_err().to_string();
    assert!(e.contains("m.urdf") && e.contains("package://other") && e.contains("not found"), "{e}");
}

#[test]
fn hand_spec_mistakes_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let (urdf, _) = dexwm_kin::builtin_sources("leap").unwrap();
    let urdf_path = dir.path().join("leap.urdf");
    std::fs::write(&urdf_path, urdf).unwrap();
    let spec_path = dir.path().join("leap.toml");
    for (spec, expected) in [
        ("name = \"x\"\nactuated = [\"99\"]\n", "joint \"99\" is not in the URDF"),
        ("name = \"x\"\nactuated = [\"index_tip_joint\"]\n", "\"index_tip_joint\" is fixed or a mimic"),
        ("name = \"x\"\nactuated = [\"1\", \"1\"]\n", "listed twice"),
        ("name = \"x\"\n[[fingers]]\nname = \"index\"\njoints = [\"1\"]\ntip = \"nail\"\n", "tip link \"nail\""),
        ("name = \"x\"\ncolour = \"red\"\n", "unknown field `colour`"),
    ] {
        std::fs::write(&spec_path, spec).unwrap();
        let e = Hand::from_files(&urdf_path, Some(&spec_path), &MeshResolver::default()).unwrap_err().to_string();
        assert!(e.contains("leap.toml") && e.contains(expected), "expected {expected:?} in {e}");
    }
    // Round trip of a spec through TOML.
    let spec = builtin_hand("xhand").unwrap().spec().clone();
    assert_eq!(HandSpec::from_toml(&spec.to_toml(), std::path::Path::new("spec.toml")).unwrap(), spec);
}

#[test]
fn fps_matches_a_naive_reference() {
    let mut r = rng(5);
    let points: Vec<[f32; 3]> = (0..3000).map(|_| [r.random(), r.random(), r.random()]).collect();
    let fast = farthest_point_sampling(&points, 300, 17);
    // Naive: recompute every distance from scratch.
    let d2 = |a: &[f32; 3], b: &[f32; 3]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
    let mut naive = vec![17usize];
    while naive.len() < 300 {
        let next = (0..points.len())
            .filter(|i| !naive.contains(i))
            .map(|i| (i, naive.iter().map(|&c| d2(&points[i], &points[c])).fold(f32::INFINITY, f32::min)))
            .fold((usize::MAX, f32::NEG_INFINITY), |best, (i, d)| if d > best.1 { (i, d) } else { best });
        naive.push(next.0);
    }
    assert_eq!(fast, naive);
    assert_eq!(farthest_point_sampling(&points[..10], 50, 0).len(), 10);
    assert!(farthest_point_sampling(&[], 5, 0).is_empty());
}

#[test]
fn hand_mesh_vertices_give_the_particles_a_recording_would() {
    // The built-in human hand moving through three poses, written as one OBJ mesh per
    // frame and read back as a recorded sequence: FPS on the first frame's vertices picks
    // the same vertices, and every frame's particles equal the kinematic placement.
    let hand = builtin_hand("human").unwrap();
    let mesh = dexwm_kin::HandMesh::new(&hand).unwrap();
    assert!(mesh.len() > 1000 && !mesh.triangles().is_empty(), "{} vertices", mesh.len());
    let mut r = rng(11);
    let frames: Vec<Vec<f64>> = (0..3).map(|_| random_q(&hand, &mut r)).collect();
    let dir = tempfile::tempdir().unwrap();
    for (t, q) in frames.iter().enumerate() {
        mesh.write_obj(&hand, q, dir.path().join(format!("frame_{t:03}.obj"))).unwrap();
    }
    let recorded = dexwm_kin::MeshSequence::load(dir.path()).unwrap();
    let picked = recorded.particle_vertices(200);
    let (chosen, set) = mesh.vertex_particles(&hand, &frames[0], 200).unwrap();
    assert_eq!(picked, chosen);
    for (t, q) in frames.iter().enumerate() {
        assert_eq!(recorded.particles(&picked, t), hand.particles(&set, q).unwrap(), "frame {t}");
    }
    // The action between frames is each vertex's displacement.
    let u: Vec<f64> = frames[1].iter().zip(&frames[0]).map(|(a, b)| a - b).collect();
    let action = hand.particle_action(&set, &frames[0], &u).unwrap();
    let (p0, p1) = (recorded.particles(&picked, 0), recorded.particles(&picked, 1));
    for ((a, x0), x1) in action.iter().zip(&p0).zip(&p1) {
        for k in 0..3 {
            assert!((a[k] - (x1[k] - x0[k])).abs() < 1e-6, "{a:?} vs {x0:?} -> {x1:?}");
        }
    }
    assert!(mesh.vertex_particles(&hand, &frames[0], mesh.len() + 1).is_err());
}

/// An axis-aligned cube of half-edge `h` centred on the origin as OBJ text (twelve triangles, outward).
fn cube_obj(h: f64) -> String {
    let mut s = String::new();
    for i in 0..8 {
        let c = |b: usize| if i & b != 0 { h } else { -h };
        s += &format!("v {} {} {}\n", c(1), c(2), c(4));
    }
    for f in ["1 3 4 2", "5 6 8 7", "1 2 6 5", "3 7 8 4", "1 5 7 3", "2 4 8 6"] {
        let v: Vec<&str> = f.split(' ').collect();
        s += &format!("f {} {} {}\nf {} {} {}\n", v[0], v[1], v[2], v[0], v[2], v[3]);
    }
    s
}

/// A hand of two mesh links: `shell` (the base) and `motor` inside it on a revolute joint.
fn shell_and_motor(dir: &std::path::Path, shell: &str, motor: &str) -> Hand {
    std::fs::write(dir.join("shell.obj"), shell).unwrap();
    std::fs::write(dir.join("motor.obj"), motor).unwrap();
    let urdf = r#"<robot name="shell"><link name="base">
        <collision><geometry><mesh filename="shell.obj"/></geometry></collision></link>
      <link name="motor"><collision><geometry><mesh filename="motor.obj"/></geometry></collision></link>
      <joint name="j" type="revolute"><parent link="base"/><child link="motor"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    std::fs::write(dir.join("shell.urdf"), urdf).unwrap();
    Hand::from_files(dir.join("shell.urdf"), None, &MeshResolver::default()).unwrap()
}

#[test]
fn particles_on_meshes_are_where_the_outside_sees_them() {
    // A 10 cm cube mesh with a 2 cm cube mesh inside (a motor in a shell): every particle
    // lies on the shell.
    let dir = tempfile::tempdir().unwrap();
    let hand = shell_and_motor(dir.path(), &cube_obj(0.05), &cube_obj(0.01));
    let set = ParticleSet::sample(&hand, 300).unwrap();
    let points = hand.particles(&set, &hand.rest_q()).unwrap();
    let on_shell = |p: &[f32; 3]| p.iter().map(|c| c.abs()).fold(0.0f32, f32::max) > 0.049;
    assert!(points.iter().all(on_shell), "{:?}", points.iter().find(|p| !on_shell(p)));
    assert!(set.links().iter().all(|&l| l == 0), "no particle on the enclosed motor");
}

#[test]
fn what_is_seen_only_through_a_slot_is_inside() {
    // The same shell with a 6 mm slot across its top face: the motor glimpses the outside
    // through it in a direction or two, not enough to be surface an object could touch.
    let (h, g) = (0.05, 0.003);
    let mut obj = String::new();
    let mut quad = |c: [[f64; 3]; 4]| {
        for v in c {
            obj += &format!("v {} {} {}\n", v[0], v[1], v[2]);
        }
        obj += "f -4 -3 -2\nf -4 -2 -1\n";
    };
    for s in [-h, h] {
        quad([[-h, -h, s], [h, -h, s], [h, h, s], [-h, h, s]].map(|[a, b, c]| [c, a, b])); // x = ±h
        quad([[-h, s, -h], [h, s, -h], [h, s, h], [-h, s, h]]); // y = ±h
    }
    quad([[-h, -h, -h], [h, -h, -h], [h, h, -h], [-h, h, -h]]); // bottom
    quad([[-h, -h, h], [-g, -h, h], [-g, h, h], [-h, h, h]]); // top, either side of the slot
    quad([[g, -h, h], [h, -h, h], [h, h, h], [g, h, h]]);
    let dir = tempfile::tempdir().unwrap();
    let hand = shell_and_motor(dir.path(), &obj, &cube_obj(0.01));
    let set = ParticleSet::sample(&hand, 500).unwrap();
    let on_motor = set.links().iter().filter(|&&l| l == 1).count();
    assert_eq!(on_motor, 0, "{on_motor} of 500 particles on the motor");
}

#[test]
fn a_twist_turns_the_whole_hand_rigidly_about_its_pivot() {
    use dexwm_kin::{Skill, SkillParams, skill_targets, twist_about};
    let mut r = rng(11);
    for name in BUILTIN_HANDS {
        let hand = builtin_hand(name).unwrap();
        let mut q0 = hand.rest_q();
        let (ix, iy, iyaw) =
            (hand.q_index("mount_x").unwrap(), hand.q_index("mount_y").unwrap(), hand.q_index("mount_yaw").unwrap());
        q0[ix] = r.random_range(-0.05..0.05);
        q0[iy] = r.random_range(-0.05..0.05);
        q0[iyaw] = r.random_range(-3.0..3.0);
        let pivot = [r.random_range(-0.03..0.03), r.random_range(-0.03..0.03)];
        let params = SkillParams { skill: Skill::PalmPress, yaw: 0.6, close: 0.0, depth: 0.01, travel: 0.0 };
        let still = skill_targets(&hand, &q0, &SkillParams { yaw: 0.0, ..params }, 4).unwrap();
        let mut twisted = skill_targets(&hand, &q0, &params, 4).unwrap();
        twist_about(&hand, &q0, &mut twisted, pivot).unwrap();
        for (t, (a, b)) in still.iter().zip(&twisted).enumerate() {
            let angle = 0.6 * (t + 1) as f64 / 4.0;
            let (sin, cos) = angle.sin_cos();
            for (pa, pb) in hand.link_poses(a).unwrap().iter().zip(hand.link_poses(b).unwrap()) {
                let (pa, pb) = (pa.translation.vector, pb.translation.vector);
                let (dx, dy) = (pa.x - pivot[0], pa.y - pivot[1]);
                let expected = [pivot[0] + cos * dx - sin * dy, pivot[1] + sin * dx + cos * dy, pa.z];
                for k in 0..3 {
                    assert!((pb[k] - expected[k]).abs() < 1e-9, "{name} step {t}: {pb:?} vs {expected:?}");
                }
            }
        }
        let mut none = Vec::new();
        assert!(twist_about(&hand, &q0, &mut none, [f64::NAN, 0.0]).is_err(), "{name}: a NaN pivot is refused");
    }
}

/// A stroke holds its curled fingers and moves the whole hand rigidly: every
/// link goes down by the depth over the descent's steps, then along the
/// heading by the travel, on every built-in hand; its start pose curls the
/// index toward closed and nothing else.
#[test]
fn a_stroke_lowers_the_curled_index_then_draws_it_along_its_heading() {
    use dexwm_kin::{
        STROKE_DESCENT, Skill, SkillParams, closed_value, index_tip, skill_targets, stroke_heading, stroke_start,
    };
    let mut r = rng(12);
    for name in BUILTIN_HANDS {
        let hand = builtin_hand(name).unwrap();
        let mut rest = hand.rest_q();
        let iyaw = hand.q_index("mount_yaw").unwrap();
        rest[iyaw] = r.random_range(-3.0..3.0);
        let q0 = stroke_start(&hand, &rest, 0.6).unwrap();
        let index = hand.spec().finger(dexwm_kin::Finger::Index).unwrap();
        for (i, (a, b)) in rest.iter().zip(&q0).enumerate() {
            let name_i = &hand.joint_names()[i];
            if index.joints.contains(name_i) {
                let want = a + (closed_value(&hand, i) - a) * 0.6;
                assert!((b - want).abs() < 1e-12, "{name} {name_i}: {b} vs {want}");
            } else {
                assert_eq!(a, b, "{name} {name_i} moved");
            }
        }
        let heading = stroke_heading(&hand, &q0).unwrap();
        assert!((heading[0].hypot(heading[1]) - 1.0).abs() < 1e-12);
        let tip = index_tip(&hand, &q0).unwrap();
        let mount = [q0[hand.q_index("mount_x").unwrap()], q0[hand.q_index("mount_y").unwrap()]];
        let towards = (tip[0] - mount[0]) * heading[0] + (tip[1] - mount[1]) * heading[1];
        assert!(towards > 0.0, "{name}: the heading points from the wrist toward the index tip");
        let (steps, depth, travel) = (8, 0.012, 0.03);
        let params = SkillParams { skill: Skill::FingerStroke, yaw: 0.0, close: 0.6, depth, travel };
        let targets = skill_targets(&hand, &q0, &params, steps).unwrap();
        assert_eq!(targets.len(), steps);
        let descent = (steps as f64 * STROKE_DESCENT).round() as usize;
        let start = hand.link_poses(&q0).unwrap();
        for (t, q) in targets.iter().enumerate() {
            let down = depth * ((t + 1) as f64 / descent as f64).min(1.0);
            let along = travel * (t + 1).saturating_sub(descent) as f64 / (steps - descent) as f64;
            let want = [heading[0] * along, heading[1] * along, -down];
            for (p0, p) in start.iter().zip(hand.link_poses(q).unwrap()) {
                let d = p.translation.vector - p0.translation.vector;
                for k in 0..3 {
                    assert!((d[k] - want[k]).abs() < 1e-9, "{name} step {t}: moved {d:?}, expected {want:?}");
                }
            }
        }
        let bad = SkillParams { travel: f64::NAN, ..params };
        assert!(skill_targets(&hand, &q0, &bad, steps).is_err(), "{name}: a NaN travel is refused");
    }
}
