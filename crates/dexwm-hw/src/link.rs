//! Byte links to a device: a serial port (real hands and emulators'
//! pseudo-terminals alike) with read deadlines.

use crate::error::{HwError, Result};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// A duplex byte stream with read deadlines.
pub trait Link: Send {
    /// Writes every byte.
    fn write_all(&mut self, bytes: &[u8]) -> Result<()>;
    /// Reads the bytes that arrive before `timeout`; 0 when none did.
    fn read_some(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize>;
    /// Drops unread input.
    fn flush_input(&mut self) -> Result<()>;
    /// The device path, for messages.
    fn name(&self) -> &str;
}

/// A serial port (`serialport`), 8N1, no flow control.
pub struct SerialLink {
    port: Box<dyn serialport::SerialPort>,
    name: String,
}

impl SerialLink {
    /// Opens `path` at `baud`.
    pub fn open(path: &str, baud: u32) -> Result<Self> {
        let port = serialport::new(path, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(10))
            .open()
            .map_err(|e| HwError::Port { port: path.into(), reason: format!("cannot open at {baud} baud: {e}") })?;
        Ok(Self { port, name: path.into() })
    }
}

impl Link for SerialLink {
    fn write_all(&mut self, bytes: &[u8]) -> Result<()> {
        self.port
            .write_all(bytes)
            .and_then(|_| self.port.flush())
            .map_err(|e| HwError::Port { port: self.name.clone(), reason: format!("write failed: {e}") })
    }

    fn read_some(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize> {
        self.port
            .set_timeout(timeout.max(Duration::from_micros(100)))
            .map_err(|e| HwError::Port { port: self.name.clone(), reason: e.to_string() })?;
        match self.port.read(buf) {
            Ok(n) => Ok(n),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut || e.kind() == std::io::ErrorKind::WouldBlock => Ok(0),
            Err(e) => Err(HwError::Port { port: self.name.clone(), reason: format!("read failed: {e}") }),
        }
    }

    fn flush_input(&mut self) -> Result<()> {
        self.port
            .clear(serialport::ClearBuffer::Input)
            .map_err(|e| HwError::Port { port: self.name.clone(), reason: e.to_string() })
    }

    fn name(&self) -> &str {
        &self.name
    }
}

/// Reads from `link` into `sink` until `done` says the bytes so far complete
/// what is awaited, or `timeout` passes; returns whether `done` was reached.
pub fn read_until(link: &mut dyn Link, timeout: Duration, sink: &mut dyn FnMut(&[u8]) -> bool) -> Result<bool> {
    let deadline = Instant::now() + timeout;
    let mut buf = [0u8; 4096];
    loop {
        let now = Instant::now();
        if now >= deadline {
            return Ok(false);
        }
        let n = link.read_some(&mut buf, deadline - now)?;
        if n > 0 && sink(&buf[..n]) {
            return Ok(true);
        }
    }
}
