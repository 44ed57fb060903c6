//! `dexwm hw`: drive real hands over serial links, and run their emulators.

use crate::error::CliError;
use crate::hands::parse_assignment;
use dexwm_data::DatasetReader;
use dexwm_hw::emulator::{AbilityDevice, Device, Emulator, Faults, LeapDevice, XHandDevice};
use dexwm_hw::{DriverOptions, Hand, Protocol};
use dexwm_kin::builtin_hand;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Port options shared by the hardware commands.
#[derive(Debug, Clone, clap::Args)]
pub struct PortArgs {
    /// Built-in hand with a driver: ability, leap, or xhand (experimental protocol).
    #[arg(long)]
    pub hand: String,
    /// Serial device (e.g. /dev/ttyUSB0, or the path `dexwm hw emulate` prints).
    #[arg(long)]
    pub port: String,
    /// Baud rate (default: the hand's: ability 460800, leap 4000000, xhand 3000000).
    #[arg(long)]
    pub baud: Option<u32>,
    /// Deadline of one transaction (ms).
    #[arg(long, default_value_t = 50)]
    pub timeout_ms: u64,
    /// Fastest joint motion the safety layer lets through (rad/s).
    #[arg(long, default_value_t = 2.0)]
    pub max_speed: f64,
}

#[derive(Debug, Clone, clap::Subcommand)]
pub enum HwCommand {
    /// Open the hand (bring-up included) and print its joints and state.
    #[command(after_help = "Example:\n  dexwm hw ping --hand leap --port /dev/ttyUSB0")]
    Ping {
        #[command(flatten)]
        port: PortArgs,
    },
    /// Stream the joint state as JSON lines.
    #[command(
        after_help = "Example:\n  dexwm hw read --hand ability --port /dev/ttyUSB0 --rate 50 --duration 10 --record ability_hw.mcap"
    )]
    Read {
        #[command(flatten)]
        port: PortArgs,
        /// Reads per second.
        #[arg(long, default_value_t = 20.0)]
        rate: f64,
        /// Seconds to stream (default: until Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
        /// Also record the stream as a dexwm dataset (one episode, domain `real`: joint states,
        /// and hand particles by forward kinematics with the wrist at the hand's rest mount).
        #[arg(long)]
        record: Option<PathBuf>,
    },
    /// Move to a pose: rest, or joint values by name (others at rest), ramped by the speed limit.
    #[command(after_help = "Example:\n  dexwm hw move --hand leap --port /dev/ttyUSB0 --q index_q1=0.8")]
    Move {
        #[command(flatten)]
        port: PortArgs,
        /// Joint values, e.g. `--q index_q1=0.8`.
        #[arg(long, value_parser = parse_assignment)]
        q: Vec<(String, f64)>,
        /// Seconds to keep commanding the pose.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
    },
    /// Play the joint trajectory of a recorded episode (its `q` per step, actuated joints).
    #[command(
        after_help = "Example:\n  dexwm hw replay --hand leap --port /dev/ttyUSB0 --data leap_pushing.mcap --episode 0"
    )]
    Replay {
        #[command(flatten)]
        port: PortArgs,
        /// A dexwm dataset recorded with the same hand.
        #[arg(long)]
        data: PathBuf,
        /// Episode index.
        #[arg(long, default_value_t = 0)]
        episode: usize,
        /// Seconds per recorded step.
        #[arg(long, default_value_t = 0.2)]
        step_seconds: f64,
    },
    /// Run a device emulator on a pseudo-terminal and print its path (until Ctrl-C).
    #[command(after_help = "Example:\n  dexwm hw emulate --hand leap --drop-every 10")]
    Emulate {
        /// ability, leap or xhand.
        #[arg(long)]
        hand: String,
        /// Drop every n-th reply.
        #[arg(long)]
        drop_every: Option<u32>,
        /// Corrupt the checksum of every n-th reply.
        #[arg(long)]
        corrupt_every: Option<u32>,
        /// Delay every reply (ms).
        #[arg(long, default_value_t = 0)]
        delay_ms: u64,
        /// Never reply.
        #[arg(long)]
        silent: bool,
    },
}

fn stop_flag() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let _ = ctrlc::set_handler(move || s.store(true, Ordering::Relaxed));
    stop
}

fn open(port: &PortArgs) -> Result<(dexwm_kin::Hand, Box<dyn Hand>), CliError> {
    let kin = builtin_hand(&port.hand)?;
    let options = DriverOptions {
        baud: port.baud,
        timeout: Duration::from_millis(port.timeout_ms.max(1)),
        max_speed: port.max_speed,
        ..DriverOptions::default()
    };
    let hand = dexwm_hw::open(&kin, &port.port, &options)?;
    Ok((kin, hand))
}

fn report(hand: &dyn Hand) {
    let f = hand.faults();
    eprintln!("faults: {}", serde_json::to_string(&f).unwrap_or_default());
}

/// Commands `target` until `seconds` pass or `stop` is set, at 100 Hz.
fn drive(hand: &mut dyn Hand, target: &[f64], seconds: f64, stop: &AtomicBool) -> Result<(), CliError> {
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < seconds && !stop.load(Ordering::Relaxed) {
        hand.command(target)?;
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}

pub fn run(command: &HwCommand) -> Result<(), CliError> {
    match command {
        HwCommand::Ping { port } => {
            let (_, mut hand) = open(port)?;
            let s = hand.read_state()?;
            println!("{} on {}: {} joints", hand.name(), port.port, hand.joint_names().len());
            for (n, q) in hand.joint_names().iter().zip(&s.position) {
                println!("  {n:<32} {q:+.4} rad");
            }
            report(hand.as_ref());
            Ok(())
        }
        HwCommand::Read { port, rate, duration, record } => {
            let (kin, mut hand) = open(port)?;
            let mut recorded: Vec<Vec<f64>> = Vec::new();
            let stop = stop_flag();
            let period = Duration::from_secs_f64(1.0 / rate.max(0.1));
            let t0 = Instant::now();
            while !stop.load(Ordering::Relaxed) && duration.is_none_or(|d| t0.elapsed().as_secs_f64() < d) {
                let s = hand.read_state()?;
                let line =
                    serde_json::json!({"t": t0.elapsed().as_secs_f64(), "joints": hand.joint_names(), "state": s});
                println!("{line}");
                if record.is_some() {
                    recorded.push(s.position.clone());
                }
                std::thread::sleep(period);
            }
            hand.stop()?;
            report(hand.as_ref());
            if let Some(path) = record {
                write_recording(&kin, &recorded, 1.0 / rate.max(0.1), path)?;
            }
            Ok(())
        }
        HwCommand::Move { port, q, seconds } => {
            let (kin, mut hand) = open(port)?;
            let m = kin.mount_dof();
            let mut target = kin.rest_q()[m..].to_vec();
            for (name, v) in q {
                let i = hand.joint_names().iter().position(|n| n == name).ok_or_else(|| {
                    CliError::Usage(format!(
                        "hand {} has no joint {name:?}; joints: {}",
                        kin.name(),
                        hand.joint_names().join(", ")
                    ))
                })?;
                target[i] = *v;
            }
            let stop = stop_flag();
            drive(hand.as_mut(), &target, *seconds, &stop)?;
            let s = hand.read_state()?;
            println!("{}", serde_json::json!({"target": target, "sent": hand.last_target(), "state": s}));
            hand.stop()?;
            report(hand.as_ref());
            Ok(())
        }
        HwCommand::Replay { port, data, episode, step_seconds } => {
            let reader = DatasetReader::open(data)?;
            let e = reader.episode(*episode)?;
            let (kin, mut hand) = open(port)?;
            if e.info.hand != kin.name() {
                return Err(CliError::Usage(format!(
                    "{}: episode {episode} was recorded with {}, not {}",
                    data.display(),
                    e.info.hand,
                    kin.name()
                )));
            }
            let m = kin.mount_dof();
            let stop = stop_flag();
            for t in 0..e.q.steps() {
                let q: Vec<f64> = e.q.step(t)[m..].iter().map(|&v| v as f64).collect();
                drive(hand.as_mut(), &q, *step_seconds, &stop)?;
                if stop.load(Ordering::Relaxed) {
                    break;
                }
            }
            hand.stop()?;
            println!("replayed {} steps of episode {episode}", e.q.steps());
            report(hand.as_ref());
            Ok(())
        }
        HwCommand::Emulate { hand, drop_every, corrupt_every, delay_ms, silent } => {
            let faults = Faults {
                drop_every: *drop_every,
                corrupt_every: *corrupt_every,
                delay: Duration::from_millis(*delay_ms),
                silent: *silent,
                ..Faults::default()
            };
            match Protocol::of_hand(hand)? {
                Protocol::Ability => serve(AbilityDevice::default(), faults, hand),
                Protocol::Leap => serve(LeapDevice::new(), faults, hand),
                Protocol::XHand => serve(XHandDevice::default(), faults, hand),
            }
        }
    }
}

/// Writes measured joint positions as one dataset episode: q = [rest mount, joints],
/// joint actions the differences to the next state, hand particles by FK.
fn write_recording(
    kin: &dexwm_kin::Hand,
    positions: &[Vec<f64>],
    step_dt: f64,
    path: &PathBuf,
) -> Result<(), CliError> {
    let set = dexwm_kin::ParticleSet::sample(kin, kin.spec().particles.reshaping)?;
    let m = kin.mount_dof();
    let qs: Vec<Vec<f64>> = positions
        .iter()
        .map(|p| {
            let mut q = kin.rest_q();
            q[m..].copy_from_slice(p);
            q
        })
        .collect();
    let mut episode = dexwm_sim::EpisodeData::new(kin, &set, dexwm_data::Task::Reshaping, 0, step_dt, 0, qs.len());
    episode.info.domain = dexwm_data::Domain::Real;
    episode.info.object_correspondence = false;
    for (t, q) in qs.iter().enumerate() {
        let next = qs.get(t + 1).unwrap_or(q);
        episode.record(kin, &set, q, next, Vec::new())?;
    }
    episode.info.params = serde_json::json!({"source": "dexwm hw read --record", "note": "no object observed"});
    let mut w = dexwm_data::DatasetWriter::create(path)?;
    w.attach_hand(kin.name(), kin.urdf_text(), &kin.spec().to_toml())?;
    episode.write(&mut w)?;
    w.finish()?;
    eprintln!("{}: {} states recorded", path.display(), qs.len());
    Ok(())
}

fn serve<D: Device>(device: D, faults: Faults, hand: &str) -> Result<(), CliError> {
    let emu = Emulator::spawn(device, faults)?;
    println!("{}", emu.path());
    eprintln!("{hand} emulator on {} (Ctrl-C to stop)", emu.path());
    let stop = stop_flag();
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let s = *emu.stats.lock().map_err(|_| CliError::Usage("emulator state poisoned".into()))?;
    eprintln!("{} bytes in, {} replies, {} faults injected", s.bytes_in, s.replies, s.injected);
    Ok(())
}
