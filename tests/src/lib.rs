//! Harness for end-to-end tests: a real daemon on an ephemeral loopback port serving a
//! simulated rig whose world the test can also read, plus a small blocking HTTP client.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use lumitexel_core::camera::Intrinsics;
use lumitexel_core::linear_image::LinearImage;
use lumitexel_daemon::{AppState, Rig, Storage, config, router};
use lumitexel_drivers::{AnyDevice, Camera, DeviceSpec, Registry};
use lumitexel_protocol::DeviceKind;
use lumitexel_simulator::camera::SimCameraConfig;
use lumitexel_simulator::world::lock;
use lumitexel_simulator::{Sensor, SensorConfig, SharedWorld, World};
use serde_json::Value;

/// The built-in rig's configuration as a TOML table, for tests to adjust.
pub fn default_rig() -> toml::Table {
    lumitexel_daemon::DEFAULT_RIG_TOML
        .parse()
        .expect("built-in rig parses")
}

/// The built-in rig with a smaller camera, so a test renders quickly.
pub fn small_rig(width: u32, height: u32) -> toml::Table {
    let mut rig = default_rig();
    let camera = rig["devices"]["camera"]
        .as_table()
        .cloned()
        .expect("camera table");
    let mut camera = camera;
    camera.insert("width".into(), i64::from(width).into());
    camera.insert("height".into(), i64::from(height).into());
    rig["devices"]
        .as_table_mut()
        .expect("devices")
        .insert("camera".into(), camera.into());
    rig
}

/// A daemon serving a simulated rig on 127.0.0.1, with the simulated world at hand.
pub struct TestDaemon {
    pub base: String,
    pub world: SharedWorld,
    pub config: toml::Table,
    pub data: tempfile::TempDir,
    /// The daemon's event stream, as the WebSocket serves it.
    pub events: tokio::sync::broadcast::Sender<lumitexel_protocol::Event>,
    agent: ureq::Agent,
    runtime: Option<tokio::runtime::Runtime>,
}

/// Status code and JSON body of a response.
#[derive(Debug, Clone)]
pub struct Reply {
    pub status: u16,
    pub body: Value,
}

impl Reply {
    /// The `error.code` of an error body.
    pub fn error_code(&self) -> &str {
        self.body["error"]["code"].as_str().unwrap_or("")
    }

    pub fn error_message(&self) -> &str {
        self.body["error"]["message"].as_str().unwrap_or("")
    }
}

impl TestDaemon {
    /// Start the daemon on an ephemeral port with `rig` as its configuration.
    pub fn start(rig: toml::Table) -> Self {
        Self::start_with_token(rig, None)
    }

    pub fn start_with_token(rig: toml::Table, token: Option<&str>) -> Self {
        Self::start_in(rig, token, tempfile::tempdir().expect("temp dir"))
    }

    /// Stop this daemon and start one serving `rig` (a new world) on the same data directory,
    /// as after a restart with another configuration.
    pub fn restart(mut self, rig: toml::Table) -> Self {
        let data = std::mem::replace(&mut self.data, tempfile::tempdir().expect("temp dir"));
        drop(self);
        Self::start_in(rig, None, data)
    }

    fn start_in(rig: toml::Table, token: Option<&str>, data: tempfile::TempDir) -> Self {
        let text = toml::to_string(&rig).expect("rig serialises");
        let parsed = config::parse(&text, "test rig").expect("test rig is valid");
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("runtime");
        let storage = Arc::new(Storage::open(data.path()).expect("storage"));
        let (events, _) = tokio::sync::broadcast::channel(1024);
        let (address, world) = runtime.block_on(async {
            // The daemon's own composition of the rig, as `serve` makes it.
            let (rig, world) = Rig::open_with_world(&parsed, events.clone()).expect("rig opens");
            // A rig of real devices only has no world; tests get an idle one to read.
            let world = world.unwrap_or_else(|| {
                World::new(parsed.simulation.clone())
                    .expect("world")
                    .shared()
            });
            let rig = Arc::new(rig);
            let state = AppState::new(rig, storage, token.map(str::to_string));
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
                .await
                .expect("bind");
            let address = listener.local_addr().expect("address");
            tokio::spawn(async move { axum::serve(listener, router(state)).await });
            (address, world)
        });
        let agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .build()
            .into();
        Self {
            base: format!("http://{address}"),
            world,
            config: rig,
            data,
            events,
            agent,
            runtime: Some(runtime),
        }
    }

    pub fn get(&self, path: &str) -> Reply {
        let response = self
            .agent
            .get(format!("{}{path}", self.base))
            .call()
            .expect("GET answered");
        reply(response)
    }

    pub fn post(&self, path: &str, body: &str) -> Reply {
        let response = self
            .agent
            .post(format!("{}{path}", self.base))
            .header("content-type", "application/json")
            .send(body)
            .expect("POST answered");
        reply(response)
    }

    /// POST `body` and insist on a 2xx answer; its JSON body.
    pub fn post_ok(&self, path: &str, body: Value) -> Value {
        let reply = self.post(path, &body.to_string());
        assert!(
            (200..300).contains(&reply.status),
            "{path} {body}: {} {:?}",
            reply.status,
            reply.body
        );
        reply.body
    }

    /// DELETE, returning the status code.
    pub fn delete(&self, path: &str) -> u16 {
        self.agent
            .delete(format!("{}{path}", self.base))
            .call()
            .expect("DELETE answered")
            .status()
            .as_u16()
    }

    /// GET with extra headers, returning status, headers and raw bytes.
    pub fn get_raw(
        &self,
        path: &str,
        headers: &[(&str, &str)],
    ) -> (u16, Vec<(String, String)>, Vec<u8>) {
        let mut request = self.agent.get(format!("{}{path}", self.base));
        for (name, value) in headers {
            request = request.header(*name, *value);
        }
        let mut response = request.call().expect("GET answered");
        let status = response.status().as_u16();
        let head = response
            .headers()
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_str().unwrap_or("").to_string()))
            .collect();
        let bytes = response.body_mut().read_to_vec().expect("body");
        (status, head, bytes)
    }

    /// The simulated camera's options as configured.
    fn camera_config(&self) -> SimCameraConfig {
        let mut options = self.config["devices"]["camera"]
            .as_table()
            .cloned()
            .expect("camera");
        for key in ["kind", "driver", "timeout_s"] {
            options.remove(key);
        }
        SimCameraConfig::from_options(&options).expect("camera options")
    }

    /// Intrinsics of the simulated camera as configured.
    pub fn intrinsics(&self) -> Intrinsics {
        self.camera_config().intrinsics()
    }

    /// The simulated camera's sensor (same size, depth, seed and temperature), for predictions.
    pub fn sensor(&self) -> Sensor {
        let camera = self.camera_config();
        let seed = camera.seed.unwrap_or_else(|| lock(&self.world).seed());
        Sensor::new(SensorConfig {
            width: camera.width,
            height: camera.height,
            bit_depth: camera.bit_depth,
            seed,
            temperature_c: camera.temperature_c,
        })
        .expect("sensor of the configured camera")
    }

    /// Folder of a capture record on disk.
    pub fn capture_dir(&self, record: &Value) -> PathBuf {
        self.data
            .path()
            .join("captures")
            .join(record["id"].as_str().expect("capture id"))
    }

    /// Read an EXR file of a capture.
    pub fn read_exr(&self, record: &Value, name: &str) -> LinearImage {
        LinearImage::read_exr(&self.capture_dir(record).join(name)).expect("EXR reads")
    }

    pub fn data_dir(&self) -> &Path {
        self.data.path()
    }
}

impl Drop for TestDaemon {
    fn drop(&mut self) {
        if let Some(runtime) = self.runtime.take() {
            runtime.shutdown_background();
        }
    }
}

fn reply(mut response: ureq::http::Response<ureq::Body>) -> Reply {
    let status = response.status().as_u16();
    let text = response.body_mut().read_to_string().unwrap_or_default();
    let body = if text.is_empty() {
        Value::Null
    } else {
        serde_json::from_str(&text).unwrap_or(Value::String(text))
    };
    Reply { status, body }
}

/// Open camera `id` through the built-in drivers' registry, as the daemon would.
pub fn open_camera(id: &str, driver: &str, options: toml::Table) -> Box<dyn Camera> {
    let spec = DeviceSpec {
        id: id.into(),
        kind: DeviceKind::Camera,
        driver: driver.into(),
        options,
    };
    match Registry::with_builtin_drivers().open(&spec) {
        Ok(AnyDevice::Camera(camera)) => camera,
        Ok(_) => panic!("driver {driver} opened something else than a camera"),
        Err(e) => panic!("opening camera {id} ({driver}): {e}"),
    }
}

/// Median of a list of values (NaN-free).
pub fn median(mut values: Vec<f64>) -> f64 {
    assert!(!values.is_empty(), "median of nothing");
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

impl TestDaemon {
    /// DELETE, returning the status code.
    pub fn agent_delete(&self, path: &str) -> u16 {
        self.agent
            .delete(format!("{}{path}", self.base))
            .call()
            .expect("DELETE answered")
            .status()
            .as_u16()
    }
}
