//! The safety layer on a controlled clock: exact targets for clamping, the
//! rate limit, the credit cap after a pause, and refusals, with exact fault counts.
#![allow(clippy::unwrap_used)]

use dexwm_hw::driver::MAX_RATE_STEP;
use dexwm_hw::{FaultCounts, Safety};
use std::time::{Duration, Instant};

fn close(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
}

#[test]
fn targets_are_clamped_and_rate_limited_exactly_on_a_controlled_clock() {
    let hand = dexwm_kin::builtin_hand("leap").unwrap();
    let mut safety = Safety::new(&hand, 2.0).unwrap();
    let (lo, hi) = (safety.lower.clone(), safety.upper.clone());
    let mid: Vec<f64> = lo.iter().zip(&hi).map(|(a, b)| (a + b) / 2.0).collect();
    let mut faults = FaultCounts::default();
    let t0 = Instant::now();
    // The first target after a reset at `mid` is 50 ms later: at most 2 rad/s × 0.05 s = 0.1 rad per joint.
    safety.reset(&mid, t0);
    let far: Vec<f64> = hi.iter().map(|h| h + 1.0).collect();
    let out = safety.filter(&far, t0 + Duration::from_millis(50), &mut faults).unwrap();
    let expected: Vec<f64> = mid.iter().zip(&hi).map(|(m, h)| (m + 0.1).min(*h)).collect();
    assert!(close(&out, &expected), "{out:?} vs {expected:?}");
    assert_eq!((faults.clamped, faults.rate_limited), (1, 1));
    // A target within reach passes unchanged and counts nothing.
    let near: Vec<f64> = out.iter().zip(&lo).map(|(o, l)| (o - 0.01).max(*l)).collect();
    let t1 = t0 + Duration::from_millis(60);
    assert!(close(&safety.filter(&near, t1, &mut faults).unwrap(), &near));
    assert_eq!((faults.clamped, faults.rate_limited), (1, 1));
    // After a pause the credit is capped at MAX_RATE_STEP: a 10 s gap moves 2 rad/s × 0.1 s.
    let t2 = t1 + Duration::from_secs(10);
    let low: Vec<f64> = lo.iter().map(|l| l - 1.0).collect();
    let step = 2.0 * MAX_RATE_STEP.as_secs_f64();
    let out = safety.filter(&low, t2, &mut faults).unwrap();
    let expected: Vec<f64> = near.iter().zip(&lo).map(|(n, l)| (n - step).max(*l)).collect();
    assert!(close(&out, &expected), "{out:?} vs {expected:?}");
    assert_eq!((faults.clamped, faults.rate_limited), (2, 2));
    // A clock that goes backwards gives no credit at all: the target stays where it was.
    let back = safety.filter(&mid, t2 - Duration::from_millis(5), &mut faults).unwrap();
    assert!(close(&back, &expected), "{back:?}");
    // NaN and wrong lengths are refused and change nothing.
    let mut nan = mid.clone();
    nan[3] = f64::NAN;
    assert!(safety.filter(&nan, t2, &mut faults).unwrap_err().to_string().contains("joint target 3"));
    assert!(safety.filter(&mid[1..], t2, &mut faults).is_err());
    assert!(close(safety.last().unwrap(), &expected));
    assert!(Safety::new(&hand, f64::NAN).is_err() && Safety::new(&hand, 0.0).is_err());
}
