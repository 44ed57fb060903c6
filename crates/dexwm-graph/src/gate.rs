//! The motion gate: a rollout hook ([`crate::DpiNet::rollout_in_with`]) that
//! holds object particles no hand particle is near. A learned model predicts
//! small spurious motion of clay far from the hand, and over a skill's steps
//! that drift changes a cost as much as the skill does; the planner can hold
//! such clay in place (`[planner] motion_gate`).

/// Puts back in `next` every particle of `object` farther than `gate` (m) from
/// every particle of `hand` (both where the step started): it keeps its place.
pub fn hold_beyond(object: &[[f32; 3]], next: &mut [[f32; 3]], hand: &[[f32; 3]], gate: f32) {
    let g2 = gate * gate;
    for (p, q) in object.iter().zip(next) {
        let near = hand.iter().any(|h| (h[0] - p[0]).powi(2) + (h[1] - p[1]).powi(2) + (h[2] - p[2]).powi(2) <= g2);
        if !near {
            *q = *p;
        }
    }
}

/// Particle positions (m).
type Points = [[f32; 3]];

/// The rollout hook of an optional gate: [`hold_beyond`] with `gate`, or
/// nothing without one; what [`crate::DpiNet::rollout_in_with`] takes.
pub fn hook(gate: Option<f32>) -> impl Fn(&Points, &Points, &mut Points) + Copy {
    move |object, hand, next| {
        if let Some(g) = gate {
            hold_beyond(object, next, hand, g);
        }
    }
}

/// Checks a gate from user input: positive and finite (m).
pub fn check_gate(gate: f32) -> crate::Result<()> {
    if gate.is_finite() && gate > 0.0 {
        Ok(())
    } else {
        Err(crate::GraphError::Input(format!("a motion gate must be a positive, finite distance in m, got {gate}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_particles_within_the_gate_of_some_hand_particle_move() {
        let object = [[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.031, 0.0]];
        let hand = [[0.0, 0.0, 0.01], [0.0, 0.06, 0.0]];
        let mut next = [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]];
        hold_beyond(&object, &mut next, &hand, 0.03);
        // The first is 1 cm from a hand particle, the third 2.9 cm from the other; the second 5 cm from both.
        assert_eq!(next, [[1.0, 0.0, 0.0], [0.05, 0.0, 0.0], [3.0, 0.0, 0.0]]);
        hold_beyond(&object, &mut next, &hand, 0.028);
        assert_eq!(next[2], object[2], "2.9 cm is beyond a 2.8 cm gate");
        // The hook: the same as `hold_beyond` with a gate, nothing without one.
        let mut by_hook = [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]];
        hook(None)(&object, &hand, &mut by_hook);
        assert_eq!(by_hook, [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]]);
        hook(Some(0.03))(&object, &hand, &mut by_hook);
        assert_eq!(by_hook, [[1.0, 0.0, 0.0], [0.05, 0.0, 0.0], [3.0, 0.0, 0.0]]);
        assert!(check_gate(0.03).is_ok());
        for bad in [0.0, -0.01, f32::NAN, f32::INFINITY] {
            assert!(check_gate(bad).unwrap_err().to_string().contains("motion gate"), "{bad}");
        }
    }
}
