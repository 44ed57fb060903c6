//! Physics of the plasticine simulator: conservation, rest, plasticity,
//! elasticity, contact, stability and determinism.
#![allow(clippy::unwrap_used)]

use dexwm_kin::{BUILTIN_HANDS, Hand, ParticleSet, builtin_hand};
use dexwm_sim::mpm::Material;
use dexwm_sim::{ReshapeSampler, ReshapingConfig, ReshapingScene, ReshapingSetup, reshaping_clay, reshaping_episode};

/// A smaller block than the default, so the tests run in seconds.
fn small() -> ReshapingConfig {
    ReshapingConfig { block_size: [0.04, 0.04, 0.03], ..ReshapingConfig::default() }
}

/// The rest pose with the palm-down hand's lowest point `gap` above the clay top, the palm over the clay.
fn above_clay(hand: &Hand, config: &ReshapingConfig, gap: f64) -> Vec<f64> {
    let mut q = hand.rest_q();
    q[hand.q_index("mount_x").unwrap()] = -0.04;
    let set = ParticleSet::sample(hand, 800).unwrap();
    let low = hand.particles(&set, &q).unwrap().iter().map(|p| p[2]).fold(f32::INFINITY, f32::min) as f64;
    q[hand.q_index("mount_z").unwrap()] += config.block_size[2] + gap - low;
    q
}

fn top(scene: &ReshapingScene<'_>) -> f32 {
    // The 99th percentile of heights: robust to a stray particle.
    let mut z: Vec<f32> = scene.clay_world().iter().map(|p| p[2]).collect();
    z.sort_by(f32::total_cmp);
    z[z.len() * 99 / 100]
}

/// Clay volume from the elastic deformation (plastic flow is volume-preserving).
fn volume(scene: &ReshapingScene<'_>) -> f64 {
    scene.clay.f.iter().map(|f| f.determinant() as f64).sum::<f64>() * scene.clay.volume as f64
}

fn press_and_lift(scene: &mut ReshapingScene<'_>, hand: &Hand, depth: f64, steps: usize) {
    let iz = hand.q_index("mount_z").unwrap();
    for _ in 0..steps {
        let mut q = scene.q().to_vec();
        q[iz] -= depth / steps as f64;
        scene.step_to(&q).unwrap();
    }
    for _ in 0..4 {
        let mut q = scene.q().to_vec();
        q[iz] += 0.01;
        scene.step_to(&q).unwrap();
    }
    scene.settle(4).unwrap();
}

#[test]
fn grid_mass_equals_clay_mass_and_a_resting_block_keeps_its_shape() {
    let hand = builtin_hand("leap").unwrap();
    let config = small();
    let setup = ReshapingSetup::new(&hand, config.clone()).unwrap();
    let mut scene = setup.scene(&above_clay(&hand, &config, 0.05)).unwrap();
    let start = scene.clay_world();
    scene.settle(20).unwrap(); // 1000 substeps
    let clay_mass = scene.clay.mass as f64 * scene.clay.len() as f64;
    assert!((scene.grid_mass() - clay_mass).abs() < 1e-4 * clay_mass, "grid {} vs clay {clay_mass}", scene.grid_mass());
    let drift = start
        .iter()
        .zip(scene.clay_world())
        .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt())
        .fold(0.0f32, f32::max);
    assert!(drift < 1e-3, "a resting block moved {drift} m");
}

#[test]
fn palm_press_leaves_a_dent_keeps_volume_and_does_not_penetrate() {
    let hand = builtin_hand("leap").unwrap();
    let config = small();
    let setup = ReshapingSetup::new(&hand, config.clone()).unwrap();
    let mut scene = setup.scene(&above_clay(&hand, &config, 0.002)).unwrap();
    let (h0, v0) = (top(&scene), volume(&scene));
    // PalmPress: 1.4 cm down (1.2 cm into the 3 cm block) while turning 0.2 rad.
    let press =
        dexwm_kin::SkillParams { skill: dexwm_kin::Skill::PalmPress, yaw: 0.2, close: 0.0, depth: 0.014, travel: 0.0 };
    for q in dexwm_kin::skill_targets(&hand, scene.q(), &press, 6).unwrap() {
        scene.step_to(&q).unwrap();
    }
    // No clay particle deeper than one grid cell inside a link.
    let cell = config.domain_size / config.solver.grid as f64;
    let shapes = hand.model().links();
    let poses = hand.link_poses(scene.q()).unwrap();
    for p in scene.clay_world() {
        let w = nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        for (l, link) in shapes.iter().enumerate() {
            for s in &link.shapes {
                assert!(
                    !s.contains(&poses[l].inverse_transform_point(&w), cell),
                    "clay particle {w:?} is inside link {} by more than a cell",
                    link.name
                );
            }
        }
    }
    press_and_lift(&mut scene, &hand, 0.0, 1);
    let (h1, v1) = (top(&scene), volume(&scene));
    assert!(h1 < h0 - 0.006, "the dent did not remain: top {h0} -> {h1}");
    assert!((v1 / v0 - 1.0).abs() < 0.1, "volume changed by {:.1}%", (v1 / v0 - 1.0) * 100.0);
}

#[test]
fn elastic_clay_springs_back() {
    let hand = builtin_hand("leap").unwrap();
    let config =
        ReshapingConfig { material: Material { yield_stress: f64::INFINITY, ..Material::default() }, ..small() };
    let setup = ReshapingSetup::new(&hand, config.clone()).unwrap();
    let mut scene = setup.scene(&above_clay(&hand, &config, 0.002)).unwrap();
    let h0 = top(&scene);
    press_and_lift(&mut scene, &hand, 0.012, 6);
    scene.settle(10).unwrap();
    let h1 = top(&scene);
    assert!(h1 > h0 - 0.003, "elastic clay stayed dented: top {h0} -> {h1}");
}

#[test]
fn the_fastest_allowed_motion_stays_finite_and_faster_is_refused() {
    let hand = builtin_hand("allegro").unwrap();
    let config = ReshapingConfig { substeps_per_step: 20, ..small() };
    let setup = ReshapingSetup::new(&hand, config.clone()).unwrap();
    let mut scene = setup.scene(&above_clay(&hand, &config, 0.002)).unwrap();
    let iz = hand.q_index("mount_z").unwrap();
    let cell = config.domain_size / config.solver.grid as f64;
    let fastest = dexwm_sim::MAX_CELLS_PER_SUBSTEP * cell * config.substeps_per_step as f64;
    let mut q = scene.q().to_vec();
    q[iz] -= fastest * 1.5;
    let e = scene.step_to(&q).unwrap_err().to_string();
    assert!(e.contains("at most"), "{e}");
    for _ in 0..4 {
        let mut q = scene.q().to_vec();
        q[iz] -= fastest * 0.999;
        scene.step_to(&q).unwrap();
    }
    assert!(scene.clay.x.iter().chain(&scene.clay.v).all(|v| v.iter().all(|c| c.is_finite())));
    assert!(scene.clay.f.iter().all(|f| f.iter().all(|c| c.is_finite())));
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let hand = builtin_hand("ability").unwrap();
    let config = ReshapingConfig { substeps_per_step: 10, ..small() };
    let setup = ReshapingSetup::new(&hand, config).unwrap();
    // Episode 2 is the third skill on its clay: the chain before it is simulated too.
    let sampler = ReshapeSampler { steps: 3, skills_per_clay: 3, ..ReshapeSampler::default() };
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| reshaping_episode(&setup, &sampler, 9, 2).unwrap())
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn unstable_and_impossible_configs_are_refused() {
    let hand = builtin_hand("leap").unwrap();
    let dt = ReshapingConfig {
        solver: dexwm_sim::mpm::Solver { dt: 1e-3, ..Default::default() },
        ..ReshapingConfig::default()
    };
    let e = ReshapingSetup::new(&hand, dt).err().unwrap().to_string();
    assert!(e.contains("solver.dt") && e.contains("unstable") && e.contains("use dt <="), "{e}");
    let big = ReshapingConfig { block_size: [0.5, 0.05, 0.05], ..ReshapingConfig::default() };
    let e = ReshapingSetup::new(&hand, big).err().unwrap().to_string();
    assert!(e.contains("does not fit"), "{e}");
    let nu = ReshapingConfig {
        material: Material { poisson_ratio: 0.5, ..Material::default() },
        ..ReshapingConfig::default()
    };
    assert!(ReshapingSetup::new(&hand, nu).err().unwrap().to_string().contains("poisson_ratio"));
}

#[test]
fn every_builtin_hand_collects_reshaping_episodes() {
    let config = ReshapingConfig {
        block_size: [0.03, 0.03, 0.02],
        substeps_per_step: 10,
        n_object: 100,
        ..ReshapingConfig::default()
    };
    // Three skills on one clay each: the later ones are placed on worked clay.
    let sampler = ReshapeSampler { steps: 2, settle_steps: 0, skills_per_clay: 3, ..ReshapeSampler::default() };
    for name in BUILTIN_HANDS {
        let hand = builtin_hand(name).unwrap();
        let setup = ReshapingSetup::new(&hand, config.clone()).unwrap();
        let chain = reshaping_clay(&setup, &sampler, None, 1, 0).unwrap_or_else(|err| panic!("{name}: {err}"));
        assert_eq!(chain.len(), 3);
        for ep in &chain {
            assert_eq!(ep.object[0].len(), 100);
            assert_eq!(ep.hand[0].len(), 200);
        }
    }
}

/// The largest displacement of a tracked clay particle over an episode (m).
fn clay_moved(ep: &dexwm_sim::EpisodeData) -> f32 {
    let (first, last) = (&ep.object[0], ep.object.last().unwrap());
    first.iter().zip(last).map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>().sqrt()).fold(0.0, f32::max)
}

#[test]
fn skills_on_one_clay_start_where_the_one_before_left_it() {
    let hand = builtin_hand("ability").unwrap();
    let config = ReshapingConfig { substeps_per_step: 10, ..small() };
    let setup = ReshapingSetup::new(&hand, config).unwrap();
    let chained = ReshapeSampler { skills_per_clay: 3, ..ReshapeSampler::default() };
    let chain = reshaping_clay(&setup, &chained, None, 4, 1).unwrap();
    assert_eq!(chain.len(), 3);
    for (k, pair) in chain.windows(2).enumerate() {
        // Setting the hand down through the air leaves the clay as it was.
        assert_eq!(pair[1].object[0], *pair[0].object.last().unwrap(), "skill {} starts elsewhere", k + 1);
        assert_ne!(pair[1].object[0], chain[0].object[0], "skill {} starts from the block", k + 1);
    }
    // The later skills work the clay (placed against its particles, not the block);
    // a random contact point beyond the clay's edge may miss it.
    let moved: Vec<f32> = chain.iter().map(clay_moved).collect();
    eprintln!("clay moved per skill (m): {moved:?}");
    assert!(moved[1..].iter().any(|&m| m > 2e-3), "{moved:?}");
    // Episode indices run over the clays: episode 4 is clay 1's second skill, and
    // the first skill on a clay is what a sampler of one skill a clay draws.
    assert_eq!(reshaping_episode(&setup, &chained, 4, 4).unwrap(), chain[1]);
    let single = ReshapeSampler { skills_per_clay: 1, ..chained.clone() };
    let first = reshaping_episode(&setup, &single, 4, 1).unwrap();
    assert_eq!(first.object, chain[0].object);
    assert_eq!(first.q, chain[0].q);
    let zero = ReshapeSampler { skills_per_clay: 0, ..chained };
    assert!(reshaping_clay(&setup, &zero, None, 4, 0).unwrap_err().to_string().contains("skill per clay"));
}

#[test]
fn a_scene_moved_to_an_equal_setup_continues_identically_and_other_setups_are_refused() {
    let hand = builtin_hand("ability").unwrap();
    let setup = ReshapingSetup::new(&hand, small()).unwrap();
    let twin = ReshapingSetup::new(&hand, small()).unwrap();
    let mut scene = setup.scene(&above_clay(&hand, setup.config(), 0.005)).unwrap();
    scene.settle(1).unwrap();
    let mut moved = scene.with_setup(&twin).unwrap();
    press_and_lift(&mut scene, &hand, 0.01, 3);
    press_and_lift(&mut moved, &hand, 0.01, 3);
    assert_eq!(scene.clay_world(), moved.clay_world());
    assert_eq!(scene.substeps(), moved.substeps());
    let other = ReshapingSetup::new(&hand, ReshapingConfig { block_size: [0.05, 0.04, 0.03], ..small() }).unwrap();
    let err = scene.with_setup(&other).err().expect("another config is refused").to_string();
    assert!(err.contains("another config"), "{err}");
}

#[test]
fn pseudo_real_episodes_are_perceived_clay_without_correspondence() {
    use dexwm_sim::{PseudoRealConfig, observe, reshaping_episode_observed};
    let hand = builtin_hand("ability").unwrap();
    let setup = ReshapingSetup::new(&hand, small()).unwrap();
    let sampler = ReshapeSampler { steps: 3, ..ReshapeSampler::default() };
    let pr = PseudoRealConfig::default();
    let t0 = std::time::Instant::now();
    let e = reshaping_episode_observed(&setup, &sampler, Some(&pr), 7, 0).unwrap();
    println!("pseudo-real episode of {} steps in {:.2} s", e.object.len(), t0.elapsed().as_secs_f64());
    assert_eq!(e.info.domain, dexwm_data::Domain::Real);
    assert!(!e.info.object_correspondence);
    let sim = reshaping_episode(&setup, &sampler, 7, 0).unwrap();
    // The same simulation (the hand moves identically), only observed differently.
    assert_eq!(sim.q, e.q);
    assert!(e.object.iter().all(|o| o.len() == setup.config().n_object));
    // Its hand particles are vertices of the hand's surface mesh at the first frame, as a
    // recording's are; the simulated data's are area-uniform samples.
    let q0: Vec<f64> = e.q[0].iter().map(|&v| v as f64).collect();
    let vertices = dexwm_kin::HandMesh::new(&hand).unwrap().vertices(&hand, &q0).unwrap();
    let on_vertex = |p: &[f32; 3]| vertices.iter().any(|v| (0..3).all(|k| (v[k] - p[k]).abs() < 1e-5));
    assert_eq!(e.hand[0].len(), sim.hand[0].len());
    assert!(e.hand[0].iter().all(on_vertex));
    assert!(!sim.hand[0].iter().all(on_vertex));
    // Observed states: every perceived point lies on the clay's surface (within the
    // rendering radius plus four standard deviations of depth noise of a clay particle;
    // the cameras are 0.35 m away) and none on the hand.
    let tolerance = (pr.surface_radius + 4.0 * (pr.noise_floor + pr.noise_per_metre * 0.35)) as f32;
    let mut scene = setup.scene(&sim.q[0].iter().map(|&v| v as f64).collect::<Vec<_>>()).unwrap();
    scene.settle(1).unwrap();
    let dense = ParticleSet::sample(&hand, pr.hand_points).unwrap();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let d = |a: &[f32; 3], b: &[f32; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    for target in sim.q.iter().skip(1) {
        let hand_pts = hand.particles(&dense, scene.q()).unwrap();
        let clay = scene.clay_world();
        let seen = observe(&pr, &clay, &hand_pts, 100, &mut rng).unwrap();
        let worst_clay = seen.iter().map(|p| clay.iter().map(|c| d(p, c)).fold(f32::MAX, f32::min)).fold(0.0, f32::max);
        let nearest_hand = seen.iter().flat_map(|p| hand_pts.iter().map(move |h| d(p, h))).fold(f32::MAX, f32::min);
        let far: Vec<_> = seen
            .iter()
            .filter(|p| clay.iter().map(|c| d(p, c)).fold(f32::MAX, f32::min) > tolerance)
            .map(|p| hand_pts.iter().map(|h| d(p, h)).fold(f32::MAX, f32::min))
            .collect();
        assert!(worst_clay < tolerance, "a perceived point {worst_clay} m from the clay: {far:?}");
        assert!(
            nearest_hand >= pr.perception.exclude_radius as f32,
            "a perceived point {nearest_hand} m from the hand"
        );
        scene.step_to(&target.iter().map(|&v| v as f64).collect::<Vec<_>>()).unwrap();
    }
}

/// The peak surface speed of random skills (the sampler's defaults, default
/// clay): per hand, the median and the largest over 64 skills of the fastest
/// hand particle's travel in one model step over the step's duration. The
/// simulator's own limit (half a grid cell per substep) bounds them.
/// `cargo test --release -p dexwm-sim --test reshaping skill_speeds -- --nocapture`
#[test]
fn skill_speeds_of_the_random_data_stay_under_the_hand_speed_cap() {
    use rand::SeedableRng;
    let sampler = ReshapeSampler::default();
    for name in ["ability", "xhand", "leap"] {
        let hand = builtin_hand(name).unwrap();
        let setup = ReshapingSetup::new(&hand, ReshapingConfig::default()).unwrap();
        let uncapped =
            ReshapingSetup::new(&hand, ReshapingConfig { max_hand_speed: None, ..Default::default() }).unwrap();
        let cap = setup.config().max_hand_speed.unwrap();
        let c = uncapped.config();
        let limit = uncapped.max_travel_per_step() / (c.solver.dt * c.substeps_per_step as f64);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut capped, mut own): (Vec<f64>, Vec<f64>) = (0..64)
            .map(|_| {
                let plan = sampler.plan(&setup, &mut rng).unwrap();
                let speed = |s: &ReshapingSetup| dexwm_sim::peak_speed(s, &plan.q0, &plan.targets).unwrap();
                (speed(&setup), speed(&uncapped))
            })
            .unzip();
        capped.sort_by(f64::total_cmp);
        own.sort_by(f64::total_cmp);
        let median = |v: &[f64]| v[v.len() / 2];
        println!(
            "{name}: peak skill speed at 50 substeps per step: median {:.2} m/s, max {:.2} (tunnelling limit {limit:.1}); \
             capped at {cap} m/s: median {:.2}, max {:.2}",
            median(&own),
            own[63],
            median(&capped),
            capped[63]
        );
        assert!(own[0] > 0.0 && own[63] <= limit, "{own:?} against {limit}");
        // The cap stretches the steps, not the motion: the same targets at most `cap` fast.
        assert!(capped[0] > 0.0 && capped[63] <= cap * (1.0 + 1e-9), "{capped:?} against {cap}");
        assert!(median(&own) > 2.0 * cap, "the sampler's skills are no longer faster than the cap: {own:?}");
    }
}

#[test]
fn optional_numbers_are_false_or_a_number_in_config_files() {
    let c: ReshapingConfig = toml::from_str("max_hand_speed = false").unwrap();
    assert_eq!(c.max_hand_speed, None);
    let c: ReshapingConfig = toml::from_str("max_hand_speed = 0.5").unwrap();
    assert_eq!(c.max_hand_speed, Some(0.5));
    assert_eq!(toml::from_str::<ReshapingConfig>("").unwrap().max_hand_speed, Some(1.0));
    let e = toml::from_str::<ReshapingConfig>("max_hand_speed = true").unwrap_err().to_string();
    assert!(e.contains("max_hand_speed"), "{e}");
    let s: ReshapeSampler = toml::from_str("footprint_margin = false").unwrap();
    assert_eq!(s.footprint_margin, None);
    // Recorded with the data as JSON, read back the same.
    for c in [ReshapingConfig::default(), ReshapingConfig { max_hand_speed: None, ..Default::default() }] {
        let back: ReshapingConfig = serde_json::from_value(serde_json::to_value(&c).unwrap()).unwrap();
        assert_eq!(back, c);
    }
}

#[test]
fn a_fast_step_runs_more_substeps_under_the_speed_cap() {
    let hand = builtin_hand("ability").unwrap();
    let config = ReshapingConfig { max_hand_speed: Some(0.5), ..small() };
    let setup = ReshapingSetup::new(&hand, config.clone()).unwrap();
    let step = config.solver.dt * config.substeps_per_step as f64;
    // Slow enough: the nominal substeps; 4 times the cap: 4 times as many.
    assert_eq!(setup.substeps_for(0.25 * step), config.substeps_per_step);
    assert_eq!(setup.substeps_for(2.0 * step), 4 * config.substeps_per_step);
    assert!((setup.step_duration(2.0 * step) - 4.0 * step).abs() < 1e-12);
    let uncapped = ReshapingSetup::new(&hand, ReshapingConfig { max_hand_speed: None, ..config.clone() }).unwrap();
    assert_eq!(uncapped.substeps_for(2.0 * step), config.substeps_per_step);
    for bad in [0.0, -1.0, f64::NAN] {
        let Err(err) = ReshapingSetup::new(&hand, ReshapingConfig { max_hand_speed: Some(bad), ..config.clone() })
        else {
            panic!("max_hand_speed {bad} was accepted");
        };
        assert!(err.to_string().contains("max_hand_speed"), "{err}");
    }
}

/// A finger stroke placed on the block starts with the curled hand's lowest
/// point over its contact point, the hand just above the clay, and carries the clay it
/// passes through the way it goes: the clay along its path ends lower and the
/// clay as a whole moves along the stroke's heading, at most at the speed cap.
#[test]
fn a_finger_stroke_carves_a_groove_and_carries_clay_along_its_heading() {
    use dexwm_kin::{Skill, stroke_heading};
    use dexwm_sim::{Obstacle, SkillPlacement, place_skill};
    let hand = builtin_hand("ability").unwrap();
    let config = small();
    let setup = ReshapingSetup::new(&hand, config.clone()).unwrap();
    let [bx, by, bz] = config.block_size;
    let (clearance, travel) = (0.002, 0.025);
    let placement = SkillPlacement {
        skill: Skill::FingerStroke,
        yaw0: 0.4,
        yaw: 0.0,
        close: 0.6,
        depth: clearance + 0.015,
        travel,
        offset: [-0.012, -0.004],
        clearance,
        press_to_contact: false,
    };
    let plan = place_skill(&setup, &Obstacle::Block([bx, by, bz]), &placement, 8).unwrap();
    let x = hand.particles(&setup.hand_particles, &plan.q0).unwrap();
    let tip = x.iter().copied().min_by(|a, b| a[2].total_cmp(&b[2])).unwrap().map(f64::from);
    assert!((tip[0] + 0.012).abs() < 1e-5 && (tip[1] + 0.004).abs() < 1e-5, "the stroke starts at {tip:?}");
    assert!((tip[2] - (bz + clearance)).abs() < 1e-5, "the hand's lowest point starts at {tip:?}");
    let heading = stroke_heading(&hand, &plan.q0).unwrap();
    let mut scene = setup.scene(&plan.q0).unwrap();
    let before = scene.clay_world();
    let lift = scene.execute_skill::<dexwm_sim::SimError>(&plan, &mut |_, _| Ok(())).unwrap();
    assert_eq!(lift, Some(0.0));
    let peak = dexwm_sim::peak_speed(&setup, &plan.q0, &plan.targets).unwrap();
    assert!(peak <= setup.config().max_hand_speed.unwrap() * (1.0 + 1e-9), "peak speed {peak}");
    let after = scene.clay_world();
    // The highest clay within 4 mm of the path's middle (in the table plane).
    let mid = [tip[0] + heading[0] * travel / 2.0, tip[1] + heading[1] * travel / 2.0];
    let near = |c: &[[f32; 3]]| {
        c.iter()
            .filter(|p| ((p[0] as f64 - mid[0]).powi(2) + (p[1] as f64 - mid[1]).powi(2)).sqrt() < 0.004)
            .map(|p| p[2])
            .fold(0.0f32, f32::max)
    };
    assert!(near(&after) < near(&before) - 0.008, "groove: top near the path {} -> {}", near(&before), near(&after));
    let shift =
        before.iter().zip(&after).map(|(a, b)| (b[0] - a[0]) as f64 * heading[0] + (b[1] - a[1]) as f64 * heading[1]);
    let mean_shift = shift.sum::<f64>() / before.len() as f64;
    assert!(mean_shift > 5e-4, "the clay moved {mean_shift} m along the heading");
}

/// The sampler draws strokes for every built-in hand: straight (no twist),
/// within their travel range (or slowed below it by the speed cap), led by
/// the curled hand's lowest point at the drawn contact point.
#[test]
fn every_builtin_hand_strokes_from_its_contact_point() {
    use dexwm_kin::Skill;
    use rand::SeedableRng;
    let sampler = ReshapeSampler { skills: vec![Skill::FingerStroke], ..ReshapeSampler::default() };
    for name in BUILTIN_HANDS {
        let hand = builtin_hand(name).unwrap();
        let setup = ReshapingSetup::new(&hand, small()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let block = setup.config().block_size;
        for _ in 0..4 {
            let placement = sampler.placement(block, &mut rng).unwrap();
            let plan = dexwm_sim::place_skill(&setup, &dexwm_sim::Obstacle::Block(block), &placement, 8).unwrap();
            let p = plan.params;
            assert_eq!((p.skill, p.yaw), (Skill::FingerStroke, 0.0), "{name}");
            assert!(p.travel > 0.0 && p.travel <= sampler.travel[1] + 1e-12, "{name}: travel {}", p.travel);
            let x = hand.particles(&setup.hand_particles, &plan.q0).unwrap();
            let (k, low) = x.iter().enumerate().min_by(|a, b| a.1[2].total_cmp(&b.1[2])).unwrap();
            let link = &hand.model().links()[setup.hand_particles.links()[k]].name;
            println!("{name}: the stroke leads with {link}");
            for c in 0..2 {
                assert!((placement.offset[c] - low[c] as f64).abs() < 1e-5, "{name}: {placement:?} led by {low:?}");
            }
        }
    }
}

#[test]
fn a_press_to_contact_starts_where_the_hand_first_meets_the_clay() {
    use dexwm_kin::Skill;
    use dexwm_sim::{Obstacle, place_skill};
    use rand::SeedableRng;
    let config = ReshapingConfig::default();
    let block = config.block_size;
    // The descent's step (2 mm) plus rounding: how far above the clearance a start may stay.
    let step = 0.002 + 1e-6;
    for name in ["ability", "xhand"] {
        let hand = builtin_hand(name).unwrap();
        let setup = ReshapingSetup::new(&hand, config.clone()).unwrap();
        let sampler = ReshapeSampler { skills: vec![Skill::PalmPress], press_to_contact: true, ..Default::default() };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let iz = hand.q_index("mount_z").unwrap();
        let (mut lowered, mut missed) = (0, 0);
        for _ in 0..24 {
            let to_contact = sampler.placement(block, &mut rng).unwrap();
            let from_top = dexwm_sim::SkillPlacement { press_to_contact: false, ..to_contact };
            let near = place_skill(&setup, &Obstacle::Block(block), &to_contact, 8).unwrap();
            let far = place_skill(&setup, &Obstacle::Block(block), &from_top, 8).unwrap();
            assert!(near.q0[iz] <= far.q0[iz] + 1e-9, "{name}: a press to contact never starts higher");
            lowered += usize::from(near.q0[iz] < far.q0[iz] - 1e-6);
            // Some part of the hand is over the block and within the clearance (plus a step) of
            // its top, unless no part of it comes over the block (offsets beyond a corner): then
            // the descent stops as deep as the block is tall.
            let c = to_contact.clearance;
            let bottomed = far.q0[iz] - near.q0[iz] > block[2] - step;
            let x = hand.particles(&setup.hand_particles, &near.q0).unwrap();
            let over = x.iter().any(|p| {
                let (px, py, pz) = (p[0] as f64, p[1] as f64, p[2] as f64);
                px.abs() < block[0] / 2.0 + c && py.abs() < block[1] / 2.0 + c && pz < block[2] + c + step
            });
            assert!(over || bottomed, "{name}: {to_contact:?} starts with no part of the hand near the clay");
            missed += usize::from(bottomed);
        }
        // The fingertip that leads a press lies beyond the block for some start yaws and offsets.
        assert!(lowered > missed, "{name}: {lowered} presses started lower, {missed} of them beside the block");
    }
}
