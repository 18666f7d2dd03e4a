//! The dashboard in a real browser: headless Chromium (Debian's `chromium`) driven over the
//! DevTools protocol loads `/`, starts a session with the form, and sees its row advance view
//! by view to `done` from the WebSocket's events, with the session's uncertainty atlas and
//! objective plot; and a manual session's placement prompt with its two previews, confirmed
//! with a click; and a capture with an automatic bracket and registration, whose row links its
//! files. Without Chromium the tests fail with how to install it (under CI=true) or say
//! they did not run.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{get, serve_with, small_rig};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .filter_map(|name| {
            let out = Command::new("which").arg(name).output().ok()?;
            out.status
                .success()
                .then(|| PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
        })
        .next()
}

/// A headless Chromium on `url`, killed on drop.
struct Browser {
    child: Child,
    profile: tempfile::TempDir,
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Browser {
    fn open(binary: &Path, url: &str) -> Self {
        let profile = tempfile::tempdir().unwrap();
        let child = Command::new(binary)
            .args([
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--remote-debugging-port=0",
                "--window-size=1280,800",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg(url)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromium starts");
        Self { child, profile }
    }

    /// The DevTools port Chromium chose (it writes it into the profile).
    fn port(&self) -> u16 {
        let file = self.profile.path().join("DevToolsActivePort");
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            if let Ok(text) = std::fs::read_to_string(&file)
                && let Some(port) = text.lines().next().and_then(|l| l.parse().ok())
            {
                return port;
            }
            assert!(Instant::now() < deadline, "chromium wrote no DevTools port");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// `GET /json/list` of the DevTools HTTP endpoint, read by its Content-Length (Chromium keeps
/// the connection open whatever the request asks).
fn devtools_list(port: u16) -> Option<String> {
    use std::io::{BufRead, BufReader, Read, Write};
    let mut stream = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    stream.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(
        stream,
        "GET /json/list HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n"
    )
    .ok()?;
    let mut reader = BufReader::new(stream);
    let mut length = 0;
    loop {
        let mut line = String::new();
        reader.read_line(&mut line).ok()?;
        let line = line.trim();
        if line.is_empty() {
            break;
        }
        if let Some((name, value)) = line.split_once(':')
            && name.eq_ignore_ascii_case("content-length")
        {
            length = value.trim().parse().ok()?;
        }
    }
    let mut body = vec![0; length];
    reader.read_exact(&mut body).ok()?;
    String::from_utf8(body).ok()
}

/// One page's DevTools connection: evaluate JavaScript and read the value back.
struct Page {
    runtime: tokio::runtime::Runtime,
    socket: tokio_tungstenite::WebSocketStream<
        tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>,
    >,
    next_id: u64,
}

impl Page {
    fn attach(port: u16) -> Self {
        let deadline = Instant::now() + Duration::from_secs(30);
        let url = loop {
            let body = devtools_list(port);
            if let Some(body) = &body {
                let targets: Value = serde_json::from_str(body).unwrap();
                if let Some(page) = targets
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|t| t["type"] == "page")
                {
                    break page["webSocketDebuggerUrl"].as_str().unwrap().to_owned();
                }
            }
            assert!(Instant::now() < deadline, "no page target: {body:?}");
            std::thread::sleep(Duration::from_millis(100));
        };
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let (socket, _) = runtime
            .block_on(tokio_tungstenite::connect_async(url))
            .expect("devtools socket");
        Self {
            runtime,
            socket,
            next_id: 1,
        }
    }

    /// The value of `expression` in the page (awaited when it is a promise).
    fn eval(&mut self, expression: &str) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        let command = json!({
            "id": id,
            "method": "Runtime.evaluate",
            "params": { "expression": expression, "returnByValue": true, "awaitPromise": true },
        });
        self.runtime.block_on(async {
            self.socket
                .send(Message::Text(command.to_string().into()))
                .await
                .unwrap();
            tokio::time::timeout(Duration::from_secs(20), async {
                loop {
                    let message = self.socket.next().await.expect("open").expect("message");
                    if let Message::Text(text) = message {
                        let reply: Value = serde_json::from_str(&text).unwrap();
                        if reply["id"] == id {
                            return reply["result"]["result"]["value"].clone();
                        }
                    }
                }
            })
            .await
            .expect("devtools answered")
        })
    }

    /// Poll `expression` until it is true; panics with `what` after `limit`.
    fn wait_for(&mut self, expression: &str, limit: Duration, what: &str) {
        let deadline = Instant::now() + limit;
        while self.eval(expression) != json!(true) {
            let row = self.eval("document.getElementById('sessions')?.innerText ?? ''");
            assert!(Instant::now() < deadline, "{what}; sessions: {row}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// Chromium, or `None` where it is missing outside CI (the test then says it did not run).
fn chromium_or_skip() -> Option<PathBuf> {
    let binary = chromium();
    if binary.is_none() {
        assert!(
            std::env::var("CI").is_err(),
            "Chromium is needed for the dashboard test: apt-get install chromium"
        );
        eprintln!("chromium not found: the dashboard test did not run");
    }
    binary
}

/// The dashboard of a daemon serving the small simulated rig, loaded in Chromium.
fn dashboard(binary: &Path, dir: &Path) -> (common::Served, Browser, Page) {
    let rig = small_rig(dir, 320, 240);
    let served = serve_with(&dir.join("data"), &["--config", &rig], Stdio::null());
    let browser = Browser::open(binary, &format!("http://{}/", served.address));
    let mut page = Page::attach(browser.port());
    page.wait_for(
        "document.readyState === 'complete' && document.querySelectorAll('#devices tr').length > 0",
        Duration::from_secs(30),
        "the dashboard lists the devices",
    );
    (served, browser, page)
}

#[test]
fn the_dashboard_starts_a_session_and_shows_it_advance_to_done() {
    let Some(binary) = chromium_or_skip() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (served, _browser, mut page) = dashboard(&binary, dir.path());
    // Two views, small atlases are what the API defaults leave big: set what the form has.
    page.eval("document.getElementById('session-views').value = '2'; true");
    page.eval("document.querySelector('#session-form button').click(); true");
    page.wait_for(
        "document.querySelectorAll('#sessions tr').length === 1",
        Duration::from_secs(30),
        "the started session gets a row",
    );
    page.wait_for(
        "(document.querySelector('#sessions tr .frames')?.innerText ?? '').startsWith('frame ')",
        Duration::from_secs(120),
        "the row shows the bracket's frames as they are stored",
    );
    page.wait_for(
        "document.querySelector('#sessions tr progress').value >= 1",
        Duration::from_secs(300),
        "the row's progress shows the first view",
    );
    let step = page.eval("document.querySelector('#sessions tr').cells[3].innerText");
    assert!(step.as_str().is_some_and(|s| s.contains("view")), "{step}");
    page.wait_for(
        "document.querySelector('#sessions tr').cells[1].innerText === 'done'",
        Duration::from_secs(600),
        "the session reaches done",
    );
    page.wait_for(
        "document.getElementById('uncertainty-picture').naturalWidth > 0 && document.getElementById('objective-picture').naturalWidth > 0 && document.getElementById('last-view-picture').naturalWidth > 0",
        Duration::from_secs(30),
        "the uncertainty atlas, the objective plot and the last view are shown",
    );
    let (status, body) = get(&served.address, "/api/v1/sessions");
    assert_eq!(status, 200);
    let sessions: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(sessions[0]["state"], "done", "{sessions}");
    assert_eq!(sessions[0]["views_done"], 2);
}

/// A manual session started from the form asks for each placement with the two previews; a
/// click on Confirm takes the session on to the next placement, and then to its first view.
#[test]
fn the_dashboard_shows_a_manual_prompt_with_previews_and_confirm_advances_the_session() {
    let Some(binary) = chromium_or_skip() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (served, _browser, mut page) = dashboard(&binary, dir.path());
    page.eval("document.getElementById('session-views').value = '2'; document.getElementById('session-manual').checked = true; true");
    page.eval("document.querySelector('#session-form button').click(); true");
    let shown = "!document.getElementById('placement').hidden && document.getElementById('camera-preview').naturalWidth > 0 && document.getElementById('light-preview').naturalWidth > 0";
    page.wait_for(
        shown,
        Duration::from_secs(120),
        "the placement prompt shows both previews",
    );
    let message = page.eval("document.getElementById('placement-message').innerText");
    let message = message.as_str().unwrap_or_default().to_owned();
    assert!(
        message.contains("put the camera at azimuth")
            && message.contains("mm from the object's centre"),
        "{message}"
    );
    let step = page.eval("document.querySelector('#sessions tr').cells[3].innerText");
    assert!(
        step.as_str()
            .is_some_and(|s| s.contains("waiting for the operator")),
        "{step}"
    );
    page.eval("document.getElementById('confirm').click(); true");
    page.wait_for(
        &format!(
            "{shown} && document.getElementById('placement-message').innerText.includes('leave the camera')"
        ),
        Duration::from_secs(120),
        "after Confirm, the session captures the silhouette and asks for the lamp",
    );
    page.eval("document.getElementById('confirm').click(); true");
    page.wait_for(
        "document.querySelector('#sessions tr progress').value >= 1",
        Duration::from_secs(300),
        "after the second Confirm the first view is measured",
    );
    let (status, body) = get(&served.address, "/api/v1/sessions");
    assert_eq!(status, 200);
    let sessions: Value = serde_json::from_str(&body).unwrap();
    assert!(
        sessions[0]["views_done"].as_u64().unwrap() >= 1,
        "{sessions}"
    );
    let id = sessions[0]["id"].as_str().unwrap().to_owned();
    let (status, body) = get(&served.address, &format!("/api/v1/sessions/{id}/prompt"));
    assert_eq!(status, 200, "{body}");
}

/// The capture form with an automatic bracket and registration: the new capture's row links
/// its HDR and frames (each downloads), and shows how well it registered.
#[test]
fn the_dashboard_captures_an_automatic_registered_bracket_and_links_its_files() {
    let Some(binary) = chromium_or_skip() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (served, _browser, mut page) = dashboard(&binary, dir.path());
    let lamp_row =
        "[...document.querySelectorAll('#devices tr')].find(r => r.cells[0].innerText === 'lamp')";
    page.eval(&format!("{lamp_row}.querySelector('button').click(); true"));
    page.wait_for(
        &format!("{lamp_row}.cells[4].innerText.startsWith('on ')"),
        Duration::from_secs(30),
        "the lamp is switched on from its row",
    );
    page.eval("document.getElementById('auto-bracket').checked = true; document.getElementById('register').checked = true; true");
    page.eval("document.querySelector('#capture button').click(); true");
    page.wait_for(
        "document.querySelector('#captures tr')?.cells[4].querySelector('a') != null",
        Duration::from_secs(180),
        "the capture's row links its HDR",
    );
    let registration = page.eval("document.querySelector('#captures tr').cells[5].innerText");
    let registration = registration.as_str().unwrap_or_default().to_owned();
    assert!(registration.starts_with("confidence "), "{registration}");
    let fetched = page.eval(
        "Promise.all([...document.querySelectorAll('#captures tr:first-child a')].map(a => fetch(a.href).then(r => r.ok && r.status === 200))).then(all => all.length >= 3 && all.every(Boolean))",
    );
    assert_eq!(fetched, json!(true), "every link of the row downloads");
    // A page opened afterwards shows what happened before it opened.
    page.eval("window.beforeReload = true; location.reload(); true");
    page.wait_for(
        "!window.beforeReload && document.readyState === 'complete' && document.getElementById('events').innerText.includes('capture_done')",
        Duration::from_secs(30),
        "a reloaded page lists the capture's events",
    );
    let (status, body) = get(&served.address, "/api/v1/captures");
    assert_eq!(status, 200);
    let captures: Value = serde_json::from_str(&body).unwrap();
    let capture = &captures[0];
    assert!(
        capture["bracket"].is_object(),
        "an automatic bracket: {capture}"
    );
    let confidence = capture["registration"]["result"]["confidence"].as_f64();
    assert!(confidence.is_some_and(|c| c > 0.5), "{capture}");
}
