//! dexwm-hw from Python: hand drivers behind the `Hand` trait, and the device emulators.

use crate::convert::from_json;
use crate::errors::HardwareError;
use dexwm_hw::emulator::{AbilityDevice, Emulator as Emu, Faults, LeapDevice, XHandDevice};
use dexwm_hw::{DriverOptions, Protocol};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::Mutex;
use std::time::Duration;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Emulator>()?;
    m.add_class::<HandDriver>()?;
    Ok(())
}

/// Maps a hardware error: wrong sizes and NaN are `ValueError`, the rest `HardwareError`.
pub fn hw_err(e: dexwm_hw::HwError) -> PyErr {
    match e {
        dexwm_hw::HwError::Refused(_) => PyValueError::new_err(e.to_string()),
        dexwm_hw::HwError::Hand { .. } => crate::errors::KinematicsError::new_err(e.to_string()),
        other => HardwareError::new_err(other.to_string()),
    }
}

enum Running {
    Ability(Emu<AbilityDevice>),
    Leap(Emu<LeapDevice>),
    XHand(Emu<XHandDevice>),
}

/// A device emulator on a pseudo-terminal: open `path` as the hand's serial port.
#[pyclass(module = "dexwm_py")]
pub struct Emulator {
    running: Mutex<Option<Running>>,
    path: String,
    hand: String,
}

#[pymethods]
impl Emulator {
    #[new]
    #[pyo3(signature = (hand, *, drop_every = None, corrupt_every = None, delay_ms = 0, silent = false))]
    fn new(
        hand: &str,
        drop_every: Option<u32>,
        corrupt_every: Option<u32>,
        delay_ms: u64,
        silent: bool,
    ) -> PyResult<Self> {
        let faults =
            Faults { drop_every, corrupt_every, delay: Duration::from_millis(delay_ms), silent, ..Faults::default() };
        let running = match Protocol::of_hand(hand).map_err(hw_err)? {
            Protocol::Ability => Running::Ability(Emu::spawn(AbilityDevice::default(), faults).map_err(hw_err)?),
            Protocol::Leap => Running::Leap(Emu::spawn(LeapDevice::new(), faults).map_err(hw_err)?),
            Protocol::XHand => Running::XHand(Emu::spawn(XHandDevice::default(), faults).map_err(hw_err)?),
        };
        let path = match &running {
            Running::Ability(e) => e.path().to_string(),
            Running::Leap(e) => e.path().to_string(),
            Running::XHand(e) => e.path().to_string(),
        };
        Ok(Self { running: Mutex::new(Some(running)), path, hand: hand.to_string() })
    }

    /// The pseudo-terminal's path.
    #[getter]
    fn path(&self) -> &str {
        &self.path
    }

    /// The emulated hand.
    #[getter]
    fn hand(&self) -> &str {
        &self.hand
    }

    /// Joint targets the device received, in its own units and channel order (one row per command).
    fn received(&self) -> PyResult<Vec<Vec<f64>>> {
        let guard = self.running.lock().map_err(|_| HardwareError::new_err("emulator state poisoned"))?;
        Ok(match guard.as_ref() {
            Some(Running::Ability(e)) => e.with(|d| d.received.iter().map(|r| r.to_vec()).collect()),
            Some(Running::Leap(e)) => {
                e.with(|d| d.received.iter().map(|r| r.iter().map(|(_, g)| *g as f64).collect()).collect())
            }
            Some(Running::XHand(e)) => e.with(|d| d.received.iter().map(|r| r.to_vec()).collect()),
            None => Vec::new(),
        })
    }

    /// Stops the emulator (also on garbage collection and on leaving a `with` block).
    fn close(&self) {
        if let Ok(mut g) = self.running.lock() {
            g.take();
        }
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    fn __exit__(
        &self,
        _exc_type: Option<Bound<'_, PyAny>>,
        _exc: Option<Bound<'_, PyAny>>,
        _tb: Option<Bound<'_, PyAny>>,
    ) {
        self.close();
    }
}

/// A real (or emulated) hand on a serial port, in the built-in hand's joint order and radians.
/// Every command passes the safety layer (NaN refused, limits clamped, speed limited).
#[pyclass(module = "dexwm_py")]
pub struct HandDriver {
    hand: Mutex<Option<Box<dyn dexwm_hw::Hand>>>,
    joints: Vec<String>,
}

fn state_dict(py: Python<'_>, s: &dexwm_hw::HandState) -> PyResult<Py<PyAny>> {
    from_json(py, &serde_json::to_value(s).map_err(|e| PyValueError::new_err(e.to_string()))?)
}

impl HandDriver {
    fn with<R>(&self, f: impl FnOnce(&mut dyn dexwm_hw::Hand) -> dexwm_hw::Result<R>) -> PyResult<R> {
        let mut g = self.hand.lock().map_err(|_| HardwareError::new_err("driver state poisoned"))?;
        let h = g.as_mut().ok_or_else(|| HardwareError::new_err("the hand is closed"))?;
        f(h.as_mut()).map_err(hw_err)
    }
}

#[pymethods]
impl HandDriver {
    #[new]
    #[pyo3(signature = (hand, port, *, baud = None, timeout_ms = 50, max_speed = 2.0))]
    fn new(
        py: Python<'_>,
        hand: &str,
        port: &str,
        baud: Option<u32>,
        timeout_ms: u64,
        max_speed: f64,
    ) -> PyResult<Self> {
        let kin = dexwm_kin::builtin_hand(hand).map_err(crate::errors::kin_err)?;
        let options = DriverOptions {
            baud,
            timeout: Duration::from_millis(timeout_ms.max(1)),
            max_speed,
            ..DriverOptions::default()
        };
        let driver = py.detach(|| dexwm_hw::open(&kin, port, &options)).map_err(hw_err)?;
        let joints = driver.joint_names().to_vec();
        Ok(Self { hand: Mutex::new(Some(driver)), joints })
    }

    /// Actuated joints, the order of every vector.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.joints.clone()
    }

    /// Joint state: `position` (rad) and, where the device reports them, `velocity`, `effort`, `touch`.
    fn read_state(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let s = py.detach(|| self.with(|h| h.read_state()))?;
        state_dict(py, &s)
    }

    /// Sends joint targets (rad, a sequence of `len(joint_names)` floats); returns the state read back.
    fn command(&self, py: Python<'_>, q: Vec<f64>) -> PyResult<Py<PyAny>> {
        let s = py.detach(|| self.with(|h| h.command(&q)))?;
        state_dict(py, &s)
    }

    /// The targets the safety layer let through last.
    fn last_target(&self) -> PyResult<Option<Vec<f64>>> {
        self.with(|h| Ok(h.last_target().map(|t| t.to_vec())))
    }

    /// Faults handled so far (timeouts, checksum errors, retries, clamps, rate limits…).
    fn faults(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let f = self.with(|h| Ok(h.faults()))?;
        from_json(py, &serde_json::to_value(f).map_err(|e| PyValueError::new_err(e.to_string()))?)
    }

    /// Puts the hand in its safe state.
    fn stop(&self, py: Python<'_>) -> PyResult<()> {
        py.detach(|| self.with(|h| h.stop()))
    }

    /// Stops the hand and closes the port.
    fn close(&self, py: Python<'_>) -> PyResult<()> {
        let taken = self.hand.lock().map_err(|_| HardwareError::new_err("driver state poisoned"))?.take();
        // Dropping a driver puts the hand in its safe state.
        py.detach(|| drop(taken));
        Ok(())
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    fn __exit__(
        &self,
        py: Python<'_>,
        _exc_type: Option<Bound<'_, PyAny>>,
        _exc: Option<Bound<'_, PyAny>>,
        _tb: Option<Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        self.close(py)
    }
}
