//! Drivers against the device emulators over pseudo-terminals: commands
//! arrive as sent, limits and rate limits hold, watchdogs fire, faults are
//! counted and survived, and the safe state is reached.
#![allow(clippy::unwrap_used)]

use dexwm_hw::codec::dynamixel::xc330 as addr;
use dexwm_hw::driver::{AbilityHand, LeapHand, XHandHand};
use dexwm_hw::emulator::{AbilityDevice, Emulator, Faults, LeapDevice, XHandDevice};
use dexwm_hw::link::SerialLink;
use dexwm_hw::{DriverOptions, Hand, HwError};
use dexwm_kin::builtin_hand;
use std::time::{Duration, Instant};

/// The tests' driver options. The injected faults fail at most two attempts of a
/// transaction in a row; the other two retries are slack for a host starved of CPU
/// (four tests and their emulators share the cores, and a late reply counts as lost).
fn options() -> DriverOptions {
    DriverOptions { timeout: Duration::from_millis(60), retries: 4, max_speed: 2.0, baud: None }
}

fn link(path: &str, baud: u32) -> Box<SerialLink> {
    Box::new(SerialLink::open(path, baud).unwrap())
}

/// Commands `q` repeatedly for `seconds` (the rate limit ramps toward it).
fn hold(hand: &mut dyn Hand, q: &[f64], seconds: f64) {
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < seconds {
        hand.command(q).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn ability_commands_limits_watchdog_faults_and_exit() {
    let kin = builtin_hand("ability").unwrap();
    let emu = Emulator::spawn(AbilityDevice::default(), Faults::default()).unwrap();
    let mut hand = AbilityHand::open(link(emu.path(), 460_800), &kin, &options()).unwrap();
    assert_eq!(hand.joint_names().len(), 6);
    // Joint order is the kinematic hand's: index, middle, ring, pinky, thumb_q1 (rotator), thumb_q2 (flexor).
    let q = [0.5, 0.6, 0.7, 0.8, -0.4, 0.9];
    hold(&mut hand, &q, 1.0);
    let s = hand.read_state().unwrap();
    for (a, b) in s.position.iter().zip(&q) {
        assert!((a - b).abs() < 0.02, "{:?} vs {q:?}", s.position);
    }
    let last = emu.with(|d| *d.received.last().unwrap());
    // Device channels: index, middle, ring, pinky, thumb flexor, thumb rotator (degrees).
    let want = [0.5f64, 0.6, 0.7, 0.8, 0.9, -0.4].map(f64::to_degrees);
    assert!(last.iter().zip(&want).all(|(a, b)| (a - b).abs() < 0.01), "{last:?} vs {want:?}");

    // Out-of-range targets arrive clamped (2.5 rad > 1.74), and steps stay under the speed limit.
    let n0 = emu.with(|d| d.received.len());
    hold(&mut hand, &[2.5, 0.6, 0.7, 0.8, -0.4, 0.9], 1.2);
    let got = emu.with(|d| d.received[n0..].to_vec());
    assert!(got.iter().all(|c| c[0] <= 1.74f64.to_degrees() + 0.01));
    assert!((got.last().unwrap()[0] - 1.74f64.to_degrees()).abs() < 0.01);
    assert!(hand.faults().clamped > 0 && hand.faults().rate_limited > 0);
    let max_step = got.windows(2).map(|w| (w[1][0] - w[0][0]).abs()).fold(0.0, f64::max);
    // 2 rad/s for at most the 100 ms the rate limit credits after a pause, plus raw rounding.
    assert!(max_step <= 2.0f64.to_degrees() * 0.1 + 0.05, "largest step {max_step}°");

    // NaN is refused before the wire.
    let n1 = emu.with(|d| d.received.len());
    let e = hand.command(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap_err();
    assert!(matches!(e, HwError::Refused(_)), "{e}");
    assert!(hand.command(&[0.1; 3]).is_err());
    assert_eq!(emu.with(|d| d.received.len()), n1);

    // Corrupted and dropped replies: retried, counted, never fatal.
    emu.set_faults(Faults {
        corrupt_every: Some(3),
        drop_every: Some(5),
        leading_zeros: 2,
        split: true,
        ..Faults::default()
    });
    for _ in 0..30 {
        hand.command(&q).unwrap();
    }
    let f = hand.faults();
    assert!(f.checksum_errors > 0 && f.timeouts > 0 && f.retries > 0, "{f:?}");

    // A silent device: a timeout error naming the port, no panic.
    emu.set_faults(Faults { silent: true, ..Faults::default() });
    let e = hand.read_state().unwrap_err().to_string();
    assert!(e.contains(emu.path()) && e.contains("no reply"), "{e}");

    // The hand's own watchdog: 300 ms after the last valid frame it leaves API mode.
    emu.set_faults(Faults::default());
    hand.command(&q).unwrap();
    assert!(emu.with(|d| d.api_mode));
    std::thread::sleep(Duration::from_millis(300));
    // The emulator's thread notices on its next tick, late where the host is starved of CPU.
    let deadline = std::time::Instant::now() + Duration::from_secs(3);
    while emu.with(|d| d.api_mode) && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(emu.with(|d| !d.api_mode && d.watchdog_trips == 1));

    // Safe state: exit API mode.
    hand.command(&q).unwrap();
    hand.stop().unwrap();
    assert!(emu.with(|d| !d.api_mode && d.exits == 1));
}

#[test]
fn leap_bring_up_sync_write_watchdog_and_faults() {
    let kin = builtin_hand("leap").unwrap();
    let emu = Emulator::spawn(LeapDevice::new(), Faults::default()).unwrap();
    let mut hand = LeapHand::open(link(emu.path(), 4_000_000), &kin, &options()).unwrap();
    emu.with(|d| {
        for s in &d.servos {
            assert_eq!(s.table[addr::OPERATING_MODE], 5, "servo {}", s.id);
            assert_eq!(s.table[addr::TORQUE_ENABLE], 1);
            assert_eq!(s.get(addr::GOAL_CURRENT, 2), 350);
            assert_eq!(s.table[addr::BUS_WATCHDOG], 5);
        }
        assert_eq!(s_p(d, 0), 450);
        assert_eq!(s_p(d, 1), 600);
    });
    let mut q = vec![0.0; 16];
    q[1] = 1.0;
    q[13] = 1.2;
    q[0] = 3.0; // beyond 1.047: clamped
    hold(&mut hand, &q, 1.0);
    let s = hand.read_state().unwrap();
    assert!((s.position[1] - 1.0).abs() < 0.01 && (s.position[0] - 1.047).abs() < 0.01, "{:?}", s.position);
    let goals = emu.with(|d| d.received.last().unwrap().clone());
    let want = |rad: f64| ((rad + std::f64::consts::PI) * 4096.0 / (2.0 * std::f64::consts::PI)).round() as i32;
    assert_eq!(goals[1], (1, want(1.0)));
    assert_eq!(goals[0], (0, want(1.047)));
    assert!(hand.faults().clamped > 0);

    // Faults: corrupted and dropped status packets are retried and counted.
    emu.set_faults(Faults { corrupt_every: Some(4), drop_every: Some(7), split: true, ..Faults::default() });
    for _ in 0..30 {
        hand.command(&q).unwrap();
    }
    let f = hand.faults();
    assert!(f.checksum_errors > 0 && f.timeouts > 0, "{f:?}");
    emu.set_faults(Faults::default());

    // The bus watchdog (100 ms): the servos stop by themselves when the host goes quiet.
    hand.command(&q).unwrap();
    std::thread::sleep(Duration::from_millis(160));
    assert!(emu.with(|d| d.watchdog_trips) >= 16);

    // Safe state on a fresh connection: hold where the servos are.
    drop(hand);
    let mut hand = LeapHand::open(link(emu.path(), 4_000_000), &kin, &options()).unwrap();
    hand.stop().unwrap();
    std::thread::sleep(Duration::from_millis(20));
    emu.with(|d| {
        for s in &d.servos {
            assert!((s.get(addr::GOAL_POSITION, 4) - s.get(addr::PRESENT_POSITION, 4)).abs() <= 2, "servo {}", s.id);
        }
    });
}

fn s_p(d: &LeapDevice, id: usize) -> i64 {
    d.servos[id].get(addr::POSITION_P, 2)
}

#[test]
fn leap_missing_servo_is_named() {
    let kin = builtin_hand("leap").unwrap();
    let emu = Emulator::spawn(LeapDevice::with_ids((0..16).filter(|&i| i != 9)), Faults::default()).unwrap();
    let e = LeapHand::open(link(emu.path(), 4_000_000), &kin, &options()).err().unwrap().to_string();
    assert!(e.contains("servo 9"), "{e}");
}

#[test]
fn xhand_commands_clamps_and_faults() {
    let kin = builtin_hand("xhand").unwrap();
    let emu = Emulator::spawn(XHandDevice::default(), Faults::default()).unwrap();
    let mut hand = XHandHand::open(link(emu.path(), 3_000_000), &kin, &options()).unwrap();
    let names = hand.joint_names().to_vec();
    let mut q = vec![0.2; 12];
    let thumb = names.iter().position(|n| n == "right_hand_thumb_bend_joint").unwrap();
    q[thumb] = 0.8;
    hold(&mut hand, &q, 0.8);
    let s = hand.read_state().unwrap();
    assert!((s.position[thumb] - 0.8).abs() < 0.01, "{:?}", s.position);
    let sent = emu.with(|d| *d.received.last().unwrap());
    assert!((sent[0] - 0.8).abs() < 1e-6, "device joint 0 is the thumb bend: {sent:?}");
    q[thumb] = 5.0;
    hold(&mut hand, &q, 1.5);
    let sent = emu.with(|d| *d.received.last().unwrap());
    assert!((sent[0] - 1.83).abs() < 1e-4, "clamped to the hand's limit: {sent:?}");
    emu.set_faults(Faults { corrupt_every: Some(3), drop_byte_every: Some(5), ..Faults::default() });
    for _ in 0..20 {
        hand.command(&q).unwrap();
    }
    let f = hand.faults();
    assert!(f.checksum_errors > 0 && f.retries > 0, "{f:?}");
    emu.set_faults(Faults { silent: true, ..Faults::default() });
    assert!(matches!(hand.read_state(), Err(HwError::Timeout { .. })));
}
