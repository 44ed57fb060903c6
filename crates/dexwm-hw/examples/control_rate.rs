//! Control-rate benchmark: round trips per second of one command of every
//! joint plus the state read back, against each device emulator on a
//! pseudo-terminal. A pty has no baud rate, so the figure is the host and
//! emulator overhead; the wire-time bound of the real link is printed next to it.
//!
//!     cargo run --release -p dexwm-hw --example control_rate [-- ROUND_TRIPS]

use dexwm_hw::driver::{AbilityHand, LeapHand, XHandHand};
use dexwm_hw::emulator::{AbilityDevice, Emulator, Faults, LeapDevice, XHandDevice};
use dexwm_hw::link::SerialLink;
use dexwm_hw::{DriverOptions, Hand, Protocol};
use std::time::Instant;

fn measure(hand: &mut dyn Hand, n: usize) -> f64 {
    let q = hand.read_state().map(|s| s.position).unwrap_or_default();
    let t0 = Instant::now();
    for _ in 0..n {
        if let Err(e) = hand.command(&q) {
            eprintln!("{}: {e}", hand.name());
            return f64::NAN;
        }
    }
    n as f64 / t0.elapsed().as_secs_f64()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(500);
    let options = DriverOptions::default();
    println!("{:<8} {:>12} {:>22} {:>16}", "hand", "round trips/s", "bytes per round trip", "wire bound (Hz)");
    for (name, bytes) in [("ability", 17 + 74), ("leap", 94 + 30 + 232), ("xhand", 297 + 2217)] {
        let kin = dexwm_kin::builtin_hand(name)?;
        let baud = Protocol::of_hand(name)?.default_baud();
        let hz = match name {
            "ability" => {
                let emu = Emulator::spawn(AbilityDevice::default(), Faults::default())?;
                let mut h = AbilityHand::open(Box::new(SerialLink::open(emu.path(), baud)?), &kin, &options)?;
                measure(&mut h, n)
            }
            "leap" => {
                let emu = Emulator::spawn(LeapDevice::new(), Faults::default())?;
                let mut h = LeapHand::open(Box::new(SerialLink::open(emu.path(), baud)?), &kin, &options)?;
                measure(&mut h, n)
            }
            _ => {
                let emu = Emulator::spawn(XHandDevice::default(), Faults::default())?;
                let mut h = XHandHand::open(Box::new(SerialLink::open(emu.path(), baud)?), &kin, &options)?;
                measure(&mut h, n)
            }
        };
        let wire = baud as f64 / 10.0 / bytes as f64;
        println!("{name:<8} {hz:>12.0} {bytes:>22} {wire:>16.0}");
    }
    Ok(())
}
