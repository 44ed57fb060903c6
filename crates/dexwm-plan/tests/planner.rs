//! The planner against known dynamics: the simulator as its own model, on a
//! small clay block, toward a target the simulator reached with a known skill.
#![allow(clippy::unwrap_used)]

mod common;
use common::{press, small_setup};

use dexwm_plan::{Optimizer, PlannerConfig, Predictor, ReshapingSimPredictor, SkillSpace, Timing, cost, plan_update};
use dexwm_sim::{Obstacle, ReshapingSetup, place_skill};

const STEPS: usize = 4;

fn lifted_rest(setup: &ReshapingSetup) -> Vec<f64> {
    dexwm_sim::start_q(setup.hand())
}

fn config(optimizer: Optimizer) -> PlannerConfig {
    PlannerConfig {
        samples: 16,
        horizon: 1,
        iterations: 4,
        execute: 1,
        optimizer,
        // The target is a press at the centre: contact points within ±1 cm of it
        // (not the whole footprint) keep this 16-sample search small.
        space: SkillSpace { steps: STEPS, footprint_margin: None, ..SkillSpace::default() },
        seed: 7,
        ..PlannerConfig::default()
    }
}

/// The settled scene, and the target: its clay after a known press.
fn scene_and_press_target(setup: &ReshapingSetup) -> (dexwm_sim::ReshapingScene<'_>, Vec<[f32; 3]>) {
    let mut scene = setup.scene(&lifted_rest(setup)).unwrap();
    scene.settle(1).unwrap();
    let mut reached = scene.clone();
    let observed = reached.object_particles();
    let plan = place_skill(setup, &Obstacle::Cloud(&observed), &press(), STEPS).unwrap();
    assert!(reached.execute_skill::<dexwm_sim::SimError>(&plan, &mut |_, _| Ok(())).unwrap().is_some());
    let target = reached.object_particles();
    (scene, target)
}

#[test]
fn mppi_and_cem_halve_the_cost_of_a_reachable_target() {
    let setup = small_setup();
    let (scene, target) = scene_and_press_target(&setup);
    let predictor = ReshapingSimPredictor::new(&scene);
    let (start_cost, _) = cost(predictor.object(), &target, None).unwrap();
    assert!(start_cost > 0.004, "the press must change the clay measurably: J0 = {start_cost}");
    for optimizer in [Optimizer::default(), Optimizer::Cem { elite_fraction: 0.25, smoothing: 0.1 }] {
        let (update, _) = plan_update(&config(optimizer.clone()), &predictor, &target, None, 0).unwrap();
        let random_best = update.iterations[0].best;
        eprintln!("{optimizer:?}: J0 {start_cost:.5}, best random {random_best:.5}, planned {:.5}", update.cost);
        assert!((update.current_cost - start_cost).abs() < 1e-9);
        assert!(
            update.cost <= 0.5 * start_cost,
            "{optimizer:?}: best {:.5} vs start {start_cost:.5} ({:?})",
            update.cost,
            update.iterations
        );
        assert!(
            update.cost < random_best,
            "{optimizer:?}: the refits must beat the best random sample ({:.5} vs {random_best:.5})",
            update.cost
        );
        // The plan's cost is what the simulator gives when the plan is carried out.
        let mut check = scene.clone();
        let mut t = Timing::default();
        let again = predictor.predict(&update.placements, STEPS, &mut (), &mut t).unwrap().unwrap();
        let (j, _) = cost(&again, &target, None).unwrap();
        assert!((j - update.cost).abs() < 1e-9);
        let observed = check.object_particles();
        let placed = place_skill(&setup, &Obstacle::Cloud(&observed), &update.placements[0], STEPS).unwrap();
        check.execute_skill::<dexwm_sim::SimError>(&placed, &mut |_, _| Ok(())).unwrap().unwrap();
        let (executed, _) = cost(&check.object_particles(), &target, None).unwrap();
        assert!((executed - update.cost).abs() < 1e-9);
    }
}

#[test]
fn plans_do_not_depend_on_the_thread_count() {
    let setup = small_setup();
    let (scene, target) = scene_and_press_target(&setup);
    let predictor = ReshapingSimPredictor::new(&scene);
    let c = PlannerConfig { samples: 4, iterations: 2, ..config(Optimizer::default()) };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| plan_update(&c, &predictor, &target, None, 3).unwrap().0)
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.choices, b.choices);
    assert_eq!(a.cost, b.cost);
    assert_eq!(a.iterations, b.iterations);
}

#[test]
fn bad_settings_and_targets_are_refused() {
    let setup = small_setup();
    let scene = setup.scene(&lifted_rest(&setup)).unwrap();
    let predictor = ReshapingSimPredictor::new(&scene);
    let target = predictor.object().to_vec();
    let bad = [
        PlannerConfig { samples: 1, ..config(Optimizer::default()) },
        PlannerConfig { execute: 2, ..config(Optimizer::default()) },
        config(Optimizer::Cem { elite_fraction: 0.0, smoothing: 0.1 }),
        config(Optimizer::Mppi { temperature: f64::NAN, update_std: false }),
        PlannerConfig { space: SkillSpace { skills: vec![], ..SkillSpace::default() }, ..config(Optimizer::default()) },
    ];
    for c in bad {
        let e = plan_update(&c, &predictor, &target, None, 0).unwrap_err().to_string();
        assert!(e.contains("planner configuration"), "{e}");
    }
    let e = plan_update(&config(Optimizer::default()), &predictor, &target[..50], None, 0).unwrap_err().to_string();
    assert!(e.contains("50 points") && e.contains("100"), "{e}");
}

/// An ensemble member for the tests: the simulator, or a model that predicts
/// that nothing moves.
enum Member<'s, 'a> {
    Simulator(ReshapingSimPredictor<'s, 'a>),
    Still(Vec<[f32; 3]>),
}

/// The state of a [`Member`]'s prediction.
enum MemberState<'a> {
    Scene(Box<dexwm_sim::ReshapingScene<'a>>),
    Still(Vec<[f32; 3]>),
}

impl<'a> Predictor for Member<'_, 'a> {
    type Scratch = ();
    type Placement = dexwm_sim::SkillPlacement;
    type State = MemberState<'a>;

    fn object(&self) -> &[[f32; 3]] {
        match self {
            Self::Simulator(p) => p.object(),
            Self::Still(object) => object,
        }
    }

    fn start(&self) -> MemberState<'a> {
        match self {
            Self::Simulator(p) => MemberState::Scene(Box::new(p.start())),
            Self::Still(object) => MemberState::Still(object.clone()),
        }
    }

    fn particles<'s>(&self, state: &'s MemberState<'a>) -> std::borrow::Cow<'s, [[f32; 3]]> {
        match (self, state) {
            (Self::Simulator(p), MemberState::Scene(scene)) => p.particles(scene),
            (_, MemberState::Still(object)) => object.into(),
            (Self::Still(_), MemberState::Scene(scene)) => scene.object_particles().into(),
        }
    }

    fn advance(
        &self,
        state: &mut MemberState<'a>,
        skill: &Self::Placement,
        steps: usize,
        scratch: &mut (),
        timing: &mut Timing,
    ) -> dexwm_plan::Result<bool> {
        match (self, state) {
            (Self::Simulator(p), MemberState::Scene(scene)) => p.advance(scene, skill, steps, scratch, timing),
            _ => Ok(true),
        }
    }
}

#[test]
fn an_ensemble_scores_by_the_mean_and_reports_each_members_costs() {
    let setup = small_setup();
    let (scene, target) = scene_and_press_target(&setup);
    // Every member predicts every candidate (screening: tests/pruning.rs).
    let c = PlannerConfig {
        samples: 4,
        iterations: 2,
        horizon: 2,
        execute: 1,
        screen: 1.0,
        ..config(Optimizer::default())
    };
    let space = c.space.clone();

    // Two copies of one model plan exactly as the model alone.
    let alone = plan_update(&c, &ReshapingSimPredictor::new(&scene), &target, None, 0).unwrap().0;
    let twins = [ReshapingSimPredictor::new(&scene), ReshapingSimPredictor::new(&scene)];
    let both = dexwm_plan::plan_update_ensemble(&c, &space, &twins, &target, None, 0).unwrap().0;
    assert_eq!((alone.choices.clone(), alone.cost), (both.choices, both.cost));
    assert_eq!(both.member_costs, vec![alone.cost; 2]);

    // The simulator and a model that predicts no motion: the mean of the two.
    let members = [Member::Simulator(ReshapingSimPredictor::new(&scene)), Member::Still(scene.object_particles())];
    let mixed = dexwm_plan::plan_update_ensemble(&c, &space, &members, &target, None, 0).unwrap().0;
    let [sim, still] = mixed.member_costs[..] else { panic!("{:?}", mixed.member_costs) };
    assert!((mixed.cost - (sim + still) / 2.0).abs() < 1e-12);
    assert_eq!(still, mixed.current_cost);
    assert!(sim < still, "the simulator predicts a gain: {sim} vs {still}");
    assert_eq!(mixed.worst_cost(), still);
    // What each member predicts of the one skill carried out, not of the plan.
    let mut t = Timing::default();
    let first = members[0].predict(&mixed.placements[..1], STEPS, &mut (), &mut t).unwrap().unwrap();
    let executed = cost(&first, &target, None).unwrap().0;
    assert_eq!(mixed.executed_costs, vec![executed, still]);
    assert_eq!(mixed.worst_executed_cost(), still);
    let whole = members[0].predict(&mixed.placements, STEPS, &mut (), &mut t).unwrap().unwrap();
    assert!((cost(&whole, &target, None).unwrap().0 - sim).abs() < 1e-12);

    let none: [Member; 0] = [];
    let e = dexwm_plan::plan_update_ensemble(&c, &space, &none, &target, None, 0).unwrap_err().to_string();
    assert!(e.contains("at least one model"), "{e}");
}
