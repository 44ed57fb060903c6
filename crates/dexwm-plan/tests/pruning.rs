//! Successive halving (`PlannerConfig::keep`): after each skill but the last
//! only the best candidates so far are predicted further. A toy model that
//! translates the object by each skill's contact offset makes the checks
//! cheap and exact.
#![allow(clippy::unwrap_used)]

use dexwm_plan::{PlannerConfig, Predictor, SkillSpace, Timing, cost, plan_update_ensemble};
use dexwm_sim::SkillPlacement;
use std::borrow::Cow;
use std::sync::Mutex;

/// Moves the object by each skill's contact offset; records what it was asked.
struct Shift {
    object: Vec<[f32; 3]>,
    target: Vec<[f32; 3]>,
    /// (skills predicted before this one, cost of the state it starts from,
    /// cost after it), one entry per skill predicted.
    calls: Mutex<Vec<(usize, f64, f64)>>,
}

impl Predictor for Shift {
    type Scratch = ();
    type Placement = SkillPlacement;
    /// The object and how many skills moved it.
    type State = (Vec<[f32; 3]>, usize);

    fn object(&self) -> &[[f32; 3]] {
        &self.object
    }

    fn start(&self) -> Self::State {
        (self.object.clone(), 0)
    }

    fn particles<'s>(&self, state: &'s Self::State) -> Cow<'s, [[f32; 3]]> {
        Cow::Borrowed(&state.0)
    }

    fn advance(
        &self,
        state: &mut Self::State,
        skill: &SkillPlacement,
        _: usize,
        _: &mut (),
        _: &mut Timing,
    ) -> dexwm_plan::Result<bool> {
        let before = cost(&state.0, &self.target, None)?.0;
        for p in &mut state.0 {
            p[0] += skill.offset[0] as f32;
            p[1] += skill.offset[1] as f32;
        }
        let after = cost(&state.0, &self.target, None)?.0;
        self.calls.lock().unwrap().push((state.1, before, after));
        state.1 += 1;
        Ok(true)
    }
}

/// A 5 × 5 × 4 lattice of 1 cm spacing, and the same moved by (2, −1) cm.
fn shift_model() -> Shift {
    let object: Vec<[f32; 3]> = (0..100)
        .map(|i| [(i % 5) as f32 * 0.01 - 0.02, ((i / 5) % 5) as f32 * 0.01 - 0.02, (i / 25) as f32 * 0.01])
        .collect();
    let target = object.iter().map(|p| [p[0] + 0.02, p[1] - 0.01, p[2]]).collect();
    Shift { object, target, calls: Mutex::new(Vec::new()) }
}

fn config(keep: f64) -> PlannerConfig {
    PlannerConfig {
        samples: 16,
        horizon: 3,
        iterations: 3,
        execute: 1,
        keep,
        space: SkillSpace { footprint_margin: None, ..SkillSpace::default() },
        seed: 5,
        ..PlannerConfig::default()
    }
}

#[test]
fn only_the_best_prefixes_are_predicted_further() {
    let model = shift_model();
    let c = PlannerConfig { iterations: 1, horizon: 2, execute: 2, keep: 0.25, ..config(1.0) };
    let space = c.space.clone();
    let update = plan_update_ensemble(&c, &space, std::slice::from_ref(&model), &model.target, None, 0).unwrap().0;
    let calls = model.calls.into_inner().unwrap();
    let mut firsts: Vec<f64> = calls.iter().filter(|c| c.0 == 0).map(|c| c.2).collect();
    let mut seconds: Vec<f64> = calls.iter().filter(|c| c.0 == 1).map(|c| c.1).collect();
    assert_eq!((firsts.len(), seconds.len()), (16, 4), "16 first skills, a quarter of them continued");
    firsts.sort_by(f64::total_cmp);
    seconds.sort_by(f64::total_cmp);
    assert_eq!(seconds, firsts[..4], "the four continued are the four best after one skill");
    assert_eq!(update.iterations[0].feasible, 4);
    // The plan's cost is one of the continued candidates' and what its skills give.
    let again = model_cost(&shift_model(), &update.placements);
    assert!((again - update.cost).abs() < 1e-12, "{again} vs {}", update.cost);
}

/// The cost of `placements` carried out by a fresh toy model.
fn model_cost(model: &Shift, placements: &[SkillPlacement]) -> f64 {
    let end = model.predict(placements, 1, &mut (), &mut Timing::default()).unwrap().unwrap();
    cost(&end, &model.target, None).unwrap().0
}

#[test]
fn halving_predicts_fewer_skills_and_still_plans_toward_the_target() {
    let mut results = Vec::new();
    for keep in [1.0, 0.5] {
        let model = shift_model();
        let c = config(keep);
        let update =
            plan_update_ensemble(&c, &c.space, std::slice::from_ref(&model), &model.target, None, 0).unwrap().0;
        let calls = model.calls.into_inner().unwrap().len();
        eprintln!("keep {keep}: {calls} skills predicted, cost {:.5} from {:.5}", update.cost, update.current_cost);
        assert!(update.cost < 0.5 * update.current_cost, "keep {keep}: {} vs {}", update.cost, update.current_cost);
        // With execute < horizon the carried-out prefix is predicted once more.
        assert!((update.executed_costs[0] - model_cost(&shift_model(), &update.placements[..1])).abs() < 1e-12);
        results.push(calls);
    }
    // Per iteration 16 + 16 + 16 skills against 16 + 8 + 4; one more for the prefix.
    assert_eq!(results, [3 * 48 + 1, 3 * 28 + 1]);
}

#[test]
fn keep_outside_its_range_is_refused() {
    let model = shift_model();
    for keep in [0.0, 1.5, f64::NAN] {
        let c = config(keep);
        let space = c.space.clone();
        assert!(space.validate().is_ok());
        let e = plan_update_ensemble(&c, &space, std::slice::from_ref(&model), &model.target, None, 0).unwrap_err();
        assert!(e.to_string().contains("keep must be in (0, 1]"), "{e}");
    }
}

#[test]
fn screening_lets_the_other_members_predict_only_the_first_members_best() {
    let (first, second) = (shift_model(), shift_model());
    let members = [first, second];
    let c = PlannerConfig { iterations: 1, horizon: 1, screen: 0.25, ..config(1.0) };
    let update = plan_update_ensemble(&c, &c.space, &members, &members[0].target, None, 0).unwrap().0;
    let [first, second] = members.map(|m| m.calls.into_inner().unwrap());
    assert_eq!((first.len(), second.len()), (16, 4), "the second member predicts a quarter of the candidates");
    let mut firsts: Vec<f64> = first.iter().map(|c| c.2).collect();
    let mut seconds: Vec<f64> = second.iter().map(|c| c.2).collect();
    firsts.sort_by(f64::total_cmp);
    seconds.sort_by(f64::total_cmp);
    assert_eq!(seconds, firsts[..4], "the four it predicts are the first member's four best");
    assert_eq!(update.iterations[0].feasible, 4);
    assert_eq!(update.member_costs.len(), 2);
    assert!((update.member_costs[0] - update.member_costs[1]).abs() < 1e-12, "{:?}", update.member_costs);
}

#[test]
fn screening_with_halving_screens_every_skill_and_keeps_the_plan() {
    // Screening takes nothing from the first member's work and halves the
    // second's at every skill; the refit sees fewer candidates (the dropped
    // ones count as infeasible), so the plan may differ, but it still plans.
    let run = |screen: f64| {
        let members = [shift_model(), shift_model()];
        let c = PlannerConfig { keep: 0.5, screen, ..config(1.0) };
        let update = plan_update_ensemble(&c, &c.space, &members, &members[0].target, None, 0).unwrap().0;
        let calls = members.map(|m| m.calls.into_inner().unwrap().len());
        (update.cost, calls)
    };
    let (full, full_calls) = run(1.0);
    let (screened, calls) = run(0.5);
    // Halving alone: 16 + 8 + 4 skills per iteration and member, one more for the executed prefix.
    assert_eq!(full_calls, [3 * 28 + 1, 3 * 28 + 1]);
    // Screening: the second member predicts half of what the first does at each skill.
    assert_eq!(calls, [3 * 28 + 1, 3 * (8 + 4 + 2) + 1]);
    assert!(screened < 0.5 * shift_model_cost() && full < 0.5 * shift_model_cost(), "{screened} vs {full}");
}

/// The toy's cost of doing nothing.
fn shift_model_cost() -> f64 {
    let m = shift_model();
    cost(&m.object, &m.target, None).unwrap().0
}

#[test]
fn screen_outside_its_range_is_refused() {
    let model = shift_model();
    for screen in [0.0, 1.5, f64::NAN] {
        let c = PlannerConfig { screen, ..config(1.0) };
        let e = plan_update_ensemble(&c, &c.space, std::slice::from_ref(&model), &model.target, None, 0).unwrap_err();
        assert!(e.to_string().contains("screen must be in (0, 1]"), "{e}");
    }
}
