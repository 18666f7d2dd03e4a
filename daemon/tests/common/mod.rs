//! The real `lumitexel` binary as a child process, and a plain HTTP/1.1 client for it.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};

pub fn lumitexel() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lumitexel"))
}

/// A `lumitexel serve` child, killed (SIGKILL) on drop.
pub struct Served {
    pub child: Child,
    pub address: String,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `lumitexel serve` on an ephemeral loopback port over `data`, the built-in rig.
pub fn serve(data: &Path) -> Served {
    serve_with(data, &[], Stdio::null())
}

/// `lumitexel serve` with `extra` arguments and its log going to `stderr`.
pub fn serve_with(data: &Path, extra: &[&str], stderr: Stdio) -> Served {
    let mut child = lumitexel()
        .args(["serve", "--listen", "127.0.0.1:0", "--data"])
        .arg(data)
        .args(extra)
        .env_remove("LUMITEXEL_TOKEN")
        .stdout(Stdio::piped())
        .stderr(stderr)
        .spawn()
        .expect("lumitexel starts");
    let stdout = child.stdout.take().expect("stdout");
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("first line");
    let address = line
        .trim()
        .strip_prefix("listening on http://")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    Served { child, address }
}

/// A plain HTTP/1.1 request, returning status and body; status 0 when the connection broke.
pub fn request(address: &str, method: &str, path: &str, body: &str) -> (u16, String) {
    request_with(address, method, path, body, &[])
}

/// `request` with extra headers (name, value).
pub fn request_with(
    address: &str,
    method: &str,
    path: &str,
    body: &str,
    headers: &[(&str, &str)],
) -> (u16, String) {
    let Ok(mut stream) = TcpStream::connect(address) else {
        return (0, String::new());
    };
    let extra: String = headers
        .iter()
        .map(|(name, value)| format!("{name}: {value}\r\n"))
        .collect();
    let sent = write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: {address}\r\nConnection: close\r\nContent-Type: application/json\r\n{extra}Content-Length: {}\r\n\r\n{body}",
        body.len()
    );
    let mut response = String::new();
    if sent.is_err() || stream.read_to_string(&mut response).is_err() {
        return (0, response);
    }
    let status = response
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let body = response
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (status, body)
}

pub fn get(address: &str, path: &str) -> (u16, String) {
    request(address, "GET", path, "")
}

pub fn post(address: &str, path: &str, body: &str) -> (u16, String) {
    request(address, "POST", path, body)
}

/// The built-in rig with a `width`×`height` camera, written into `dir` for `--config`.
pub fn small_rig(dir: &Path, width: u32, height: u32) -> String {
    let text = lumitexel_daemon::DEFAULT_RIG_TOML
        .replacen("width = 1024", &format!("width = {width}"), 1)
        .replacen("height = 768", &format!("height = {height}"), 1);
    let path = dir.join("rig.toml");
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// The built-in rig with a `width`×`height` camera, the mirror-sphere bar beside the object and
/// a ring flash on the lens for light calibration, written into `dir` for `--config`.
pub fn flash_rig(dir: &Path, width: u32, height: u32) -> String {
    let path = small_rig(dir, width, height);
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replacen(
            "[simulation]\n",
            "[simulation]\nprops = [\"mirror_spheres\"]\n",
            1,
        )
        .replacen(
            "intensity_w_sr = 20.0\n",
            "intensity_w_sr = 20.0\nradius_m = 0.03\n",
            1,
        )
        + r#"
[devices.ring_flash]
kind = "lamp"
driver = "sim"
mount = "camera"
intensity_w_sr = 5.0
radius_m = 0.04

[light_calibration]
flash = "ring_flash"
"#;
    std::fs::write(&path, text).unwrap();
    path
}
