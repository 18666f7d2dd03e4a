//! Serving an emulated device on the master side of a pseudo-terminal, on a thread of its own:
//! the host opens the slave path like any serial port.

use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};

/// A device behind a serial line, driven by the server's thread.
pub trait PtyDevice: Send + 'static {
    /// Bytes from the host at clock time `now` (seconds since the server started).
    fn input(&mut self, bytes: &[u8], now: f64);
    /// Advance to `now`; the bytes to send to the host.
    fn tick(&mut self, now: f64) -> Vec<u8>;
    /// The host opened the port (asserting DTR, as a real adapter does).
    fn opened(&mut self, _now: f64) {}
}

struct Shared<D> {
    device: Mutex<D>,
    changed: Condvar,
    stop: AtomicBool,
    epoch: Instant,
}

impl<D> Shared<D> {
    fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn lock(&self) -> MutexGuard<'_, D> {
        self.device.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A device served on a pseudo-terminal; dropping it stops the thread.
pub struct PtyServer<D> {
    shared: Arc<Shared<D>>,
    thread: Option<JoinHandle<()>>,
}

impl<D: PtyDevice> PtyServer<D> {
    /// Serve `device` on a new pseudo-terminal; returns the server and the slave's path.
    pub fn start(device: D, name: &str) -> io::Result<(Self, String)> {
        let (master, slave) = TTYPort::pair().map_err(io::Error::from)?;
        let path = slave
            .name()
            .ok_or_else(|| io::Error::other("pseudo-terminal without a name"))?;
        // Closing our end of the slave leaves the master hung up until the host opens it.
        drop(slave);
        let shared = Arc::new(Shared {
            device: Mutex::new(device),
            changed: Condvar::new(),
            stop: AtomicBool::new(false),
            epoch: Instant::now(),
        });
        let thread = thread::Builder::new().name(name.to_owned()).spawn({
            let shared = shared.clone();
            move || serve(master, &shared)
        })?;
        let server = Self {
            shared,
            thread: Some(thread),
        };
        Ok((server, path))
    }

    /// Run `f` on the device at the current clock time.
    pub fn with<R>(&self, f: impl FnOnce(&mut D, f64) -> R) -> R {
        f(&mut self.shared.lock(), self.shared.now())
    }

    /// Wait up to `timeout` until `f` returns a value, re-checking after every tick.
    pub fn wait_for<R>(
        &self,
        timeout: Duration,
        mut f: impl FnMut(&mut D, f64) -> Option<R>,
    ) -> Option<R> {
        let deadline = Instant::now() + timeout;
        let mut device = self.shared.lock();
        loop {
            if let Some(value) = f(&mut device, self.shared.now()) {
                return Some(value);
            }
            let left = deadline.checked_duration_since(Instant::now())?;
            device = self
                .shared
                .changed
                .wait_timeout(device, left)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }
}

impl<D> Drop for PtyServer<D> {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Read the host's bytes, advance the device about every millisecond, write its output.
fn serve<D: PtyDevice>(mut master: TTYPort, shared: &Shared<D>) {
    let mut buf = [0u8; 1024];
    let mut open = false;
    if master.set_timeout(Duration::from_millis(1)).is_err() {
        return;
    }
    while !shared.stop.load(Ordering::Relaxed) {
        let (n, now_open) = match master.read(&mut buf) {
            Ok(n) => (n, true),
            Err(e) if e.kind() == io::ErrorKind::TimedOut => (0, true),
            Err(_) => (0, false),
        };
        let output = {
            let mut device = shared.lock();
            let now = shared.now();
            if now_open && !open {
                device.opened(now);
            }
            device.input(&buf[..n], now);
            device.tick(now)
        };
        open = now_open;
        if open && !output.is_empty() {
            let _ = master.write_all(&output);
        }
        shared.changed.notify_all();
        if !open {
            thread::sleep(Duration::from_millis(2));
        }
    }
}
