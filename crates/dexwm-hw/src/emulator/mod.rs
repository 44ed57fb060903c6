//! Device emulators on pseudo-terminals: each answers like its device (same
//! bytes, checksums and silences) and runs simple joint dynamics, so drivers,
//! the CLI and vendor SDKs can be tested without hardware.

mod ability;
mod leap;
mod xhand;

pub use ability::AbilityDevice;
pub use leap::{LeapDevice, Servo};
pub use xhand::XHandDevice;

use crate::error::{HwError, Result};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use std::io::{Read, Write};
use std::os::fd::{AsFd, OwnedFd};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A device model: bytes in, reply packets out, dynamics over time.
pub trait Device: Send + 'static {
    /// Bytes from the host; returns the reply packets (each one write on the real device).
    fn receive(&mut self, bytes: &[u8], now: Instant) -> Vec<Vec<u8>>;
    /// Advances joint dynamics and watchdogs to `now`.
    fn tick(&mut self, now: Instant);
}

/// Faults the emulator injects into its replies.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// Drop every n-th reply.
    pub drop_every: Option<u32>,
    /// Corrupt every n-th reply: flip the bits of its second-last byte (a
    /// checksum or CRC byte in every protocol here, not a frame delimiter).
    pub corrupt_every: Option<u32>,
    /// Drop one byte from the middle of every n-th reply.
    pub drop_byte_every: Option<u32>,
    /// Delay every reply.
    pub delay: Duration,
    /// Send nothing at all.
    pub silent: bool,
    /// Write replies one byte at a time.
    pub split: bool,
    /// Prefix replies with `00` bytes (RS-485 adapters do).
    pub leading_zeros: usize,
}

/// What the runner did, for tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunnerStats {
    /// Bytes received.
    pub bytes_in: u64,
    /// Replies written.
    pub replies: u64,
    /// Replies dropped, corrupted or shortened by fault injection.
    pub injected: u64,
}

/// A running emulator: the pty path to open, and its device state.
pub struct Emulator<D: Device> {
    path: String,
    /// The device state (lock to inspect what it received).
    pub device: Arc<Mutex<D>>,
    /// The fault settings (change them while it runs).
    pub faults: Arc<Mutex<Faults>>,
    /// Counters.
    pub stats: Arc<Mutex<RunnerStats>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Period of the emulator's dynamics when no bytes arrive.
pub const TICK: Duration = Duration::from_millis(1);

fn raw_mode(fd: &impl AsFd) -> Result<()> {
    use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
    let err = |e: nix::Error| HwError::Port { port: "pty".into(), reason: format!("raw mode: {e}") };
    let mut t = tcgetattr(fd).map_err(err)?;
    cfmakeraw(&mut t);
    tcsetattr(fd, SetArg::TCSANOW, &t).map_err(err)
}

impl<D: Device> Emulator<D> {
    /// Opens a pseudo-terminal and runs `device` on it in a thread.
    pub fn spawn(device: D, faults: Faults) -> Result<Self> {
        let pty = nix::pty::openpty(None, None)
            .map_err(|e| HwError::Port { port: "pty".into(), reason: format!("openpty failed: {e}") })?;
        raw_mode(&pty.master)?;
        raw_mode(&pty.slave)?;
        let path = nix::unistd::ttyname(&pty.slave)
            .map_err(|e| HwError::Port { port: "pty".into(), reason: format!("no name for the pty: {e}") })?
            .display()
            .to_string();
        let device = Arc::new(Mutex::new(device));
        let faults = Arc::new(Mutex::new(faults));
        let stats = Arc::new(Mutex::new(RunnerStats::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (d, f, s, st) = (device.clone(), faults.clone(), stats.clone(), stop.clone());
        let (master, slave) = (pty.master, pty.slave);
        let thread = std::thread::Builder::new()
            .name(format!("dexwm-emulator {path}"))
            .spawn(move || run(master, slave, d, f, s, st))
            .map_err(|e| HwError::Port { port: "pty".into(), reason: format!("cannot start the emulator: {e}") })?;
        Ok(Self { path, device, faults, stats, stop, thread: Some(thread) })
    }

    /// The pseudo-terminal to open as the device's serial port.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Changes the injected faults.
    pub fn set_faults(&self, faults: Faults) {
        if let Ok(mut f) = self.faults.lock() {
            *f = faults;
        }
    }

    /// Runs `f` on the device state.
    pub fn with<R>(&self, f: impl FnOnce(&mut D) -> R) -> R {
        let mut d = self.device.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut d)
    }
}

impl<D: Device> Drop for Emulator<D> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run<D: Device>(
    master: OwnedFd,
    _slave: OwnedFd,
    device: Arc<Mutex<D>>,
    faults: Arc<Mutex<Faults>>,
    stats: Arc<Mutex<RunnerStats>>,
    stop: Arc<AtomicBool>,
) {
    // The slave stays open here, so the master never reads EOF/EIO while no host is connected.
    let mut file = std::fs::File::from(master);
    let mut buf = [0u8; 4096];
    let mut count: u32 = 0;
    while !stop.load(Ordering::Relaxed) {
        let ready = {
            let mut fds = [PollFd::new(file.as_fd(), PollFlags::POLLIN)];
            poll(&mut fds, PollTimeout::from(TICK.as_millis() as u16)).unwrap_or(0) > 0
                && fds[0].revents().is_some_and(|r| r.contains(PollFlags::POLLIN))
        };
        let now = Instant::now();
        let replies = if ready {
            match file.read(&mut buf) {
                Ok(n) if n > 0 => {
                    if let Ok(mut s) = stats.lock() {
                        s.bytes_in += n as u64;
                    }
                    device.lock().map(|mut d| d.receive(&buf[..n], now)).unwrap_or_default()
                }
                _ => {
                    std::thread::sleep(TICK);
                    Vec::new()
                }
            }
        } else {
            Vec::new()
        };
        if let Ok(mut d) = device.lock() {
            d.tick(now);
        }
        let f = faults.lock().map(|f| f.clone()).unwrap_or_default();
        for mut reply in replies {
            count = count.wrapping_add(1);
            let hit = |every: Option<u32>| every.is_some_and(|n| n > 0 && count.is_multiple_of(n));
            let injected = f.silent || hit(f.drop_every) || hit(f.corrupt_every) || hit(f.drop_byte_every);
            if let Ok(mut s) = stats.lock() {
                s.replies += 1;
                s.injected += u64::from(injected);
            }
            if f.silent || hit(f.drop_every) {
                continue;
            }
            if hit(f.corrupt_every) && reply.len() >= 2 {
                let i = reply.len() - 2;
                reply[i] ^= 0x5A;
            }
            if hit(f.drop_byte_every) && reply.len() > 2 {
                reply.remove(reply.len() / 2);
            }
            if !f.delay.is_zero() {
                std::thread::sleep(f.delay);
            }
            let mut out = vec![0u8; f.leading_zeros];
            out.extend(reply);
            let ok =
                if f.split { out.chunks(1).all(|c| file.write_all(c).is_ok()) } else { file.write_all(&out).is_ok() };
            if !ok {
                break;
            }
        }
    }
}
