//! `GET /api/v1/events`: a WebSocket streaming every `Event` as a JSON text message;
//! `GET /api/v1/events/recent`: the last events sent, so a page just opened shows them too.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

use axum::Json;
use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use lumitexel_protocol::{ErrorBody, Event, RecentEvent};
use tokio::sync::broadcast::{self, Receiver, error::RecvError};

use super::AppState;
use crate::actor::lock;

/// How many events `recent` keeps.
pub const RECENT_EVENTS: usize = 200;

/// The last `RECENT_EVENTS` events of a sender, oldest first, kept by a thread of its own
/// that ends with the sender (or at the first event after the last reader let go).
#[derive(Default)]
pub struct RecentEvents {
    kept: Mutex<VecDeque<RecentEvent>>,
}

impl RecentEvents {
    /// Start keeping what `events` sends from now on.
    pub fn follow(events: &broadcast::Sender<Event>) -> Arc<Self> {
        let recent = Arc::new(Self::default());
        let (keeper, mut receiver) = (recent.clone(), events.subscribe());
        let started = std::thread::Builder::new()
            .name("recent-events".into())
            .spawn(move || {
                // Until the sender closes, or nobody can read what is kept.
                while Arc::strong_count(&keeper) > 1 {
                    match receiver.blocking_recv() {
                        Ok(event) => keeper.keep(event),
                        Err(RecvError::Lagged(_)) => {}
                        Err(RecvError::Closed) => break,
                    }
                }
            });
        if let Err(e) = started {
            tracing::warn!("recent events are not kept: {e}");
        }
        recent
    }

    fn keep(&self, event: Event) {
        let unix_ms = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as u64);
        let mut kept = lock(&self.kept);
        if kept.len() == RECENT_EVENTS {
            kept.pop_front();
        }
        kept.push_back(RecentEvent { unix_ms, event });
    }

    /// What was kept, oldest first.
    pub fn list(&self) -> Vec<RecentEvent> {
        lock(&self.kept).iter().cloned().collect()
    }
}

/// The last events the daemon sent (at most `RECENT_EVENTS`), oldest first.
#[utoipa::path(get, path = "/api/v1/events/recent", tag = "events",
    responses((status = 200, body = Vec<RecentEvent>), (status = 401, body = ErrorBody)))]
pub async fn recent(State(state): State<AppState>) -> Json<Vec<RecentEvent>> {
    Json(state.recent_events.list())
}

/// Subscribe before the upgrade so no event after the handshake is missed.
#[utoipa::path(get, path = "/api/v1/events", tag = "events",
    params(("token" = Option<String>, Query, description = "The API token, for clients that cannot set headers")),
    responses((status = 101, description = "WebSocket of `Event` JSON text messages", body = Event),
        (status = 401, body = ErrorBody)))]
pub async fn events(State(state): State<AppState>, upgrade: WebSocketUpgrade) -> Response {
    let receiver = state.events.subscribe();
    upgrade.on_upgrade(move |socket| stream(socket, receiver))
}

/// Forward events until the client leaves; a client too slow to keep up skips what it missed.
async fn stream(mut socket: WebSocket, mut events: Receiver<Event>) {
    loop {
        tokio::select! {
            event = events.recv() => match event {
                Ok(event) => {
                    let Ok(text) = serde_json::to_string(&event) else { continue };
                    if socket.send(Message::Text(text.into())).await.is_err() {
                        break;
                    }
                }
                Err(RecvError::Lagged(missed)) => tracing::debug!(missed, "event client lagged; skipping"),
                Err(RecvError::Closed) => break,
            },
            incoming = socket.recv() => match incoming {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                Some(Ok(_)) => {}
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use lumitexel_protocol::{DeviceState, DeviceStatus, Event, LampStatus};
    use tokio_tungstenite::tungstenite::Message;

    use crate::fake;

    #[test]
    fn recent_events_keep_the_last_ones_in_order() {
        let (events, _rx) = tokio::sync::broadcast::channel(1024);
        let recent = super::RecentEvents::follow(&events);
        let stop = |i: usize| Event::EmergencyStop {
            reason: format!("{i}"),
        };
        for i in 0..super::RECENT_EVENTS + 5 {
            events.send(stop(i)).unwrap();
        }
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while recent.list().last().map(|r| &r.event) != Some(&stop(super::RECENT_EVENTS + 4)) {
            assert!(
                std::time::Instant::now() < deadline,
                "{:?}",
                recent.list().last()
            );
            std::thread::yield_now();
        }
        let kept = recent.list();
        assert_eq!(kept.len(), super::RECENT_EVENTS);
        assert_eq!(kept[0].event, stop(5));
        assert!(kept.windows(2).all(|w| w[0].unix_ms <= w[1].unix_ms));
    }

    /// Serve on a loopback port and read events over a real WebSocket.
    #[tokio::test]
    async fn events_stream_as_json_over_the_websocket() {
        use futures_util::StreamExt;
        let (state, _world, _dir) = fake::state(Some("tok"));
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let address = listener.local_addr().unwrap();
        let server =
            tokio::spawn(axum::serve(listener, crate::api::router(state.clone())).into_future());
        let refused =
            tokio_tungstenite::connect_async(format!("ws://{address}/api/v1/events")).await;
        assert!(refused.is_err(), "no token, no stream");
        let (mut socket, _) =
            tokio_tungstenite::connect_async(format!("ws://{address}/api/v1/events?token=tok"))
                .await
                .unwrap();
        state
            .rig
            .device("lamp")
            .unwrap()
            .lamp()
            .unwrap()
            .lamp_set(true, 0.5)
            .await
            .unwrap();
        state
            .rig
            .device("lamp")
            .unwrap()
            .observe(DeviceState::Busy, None);
        let mut next = async || {
            let message = socket.next().await.unwrap().unwrap();
            let Message::Text(text) = message else {
                panic!("expected text, got {message:?}")
            };
            serde_json::from_str::<Event>(&text).unwrap()
        };
        let switched = next().await;
        assert_eq!(
            switched,
            Event::DeviceState {
                device: "lamp".into(),
                state: DeviceState::Idle,
                status: Some(DeviceStatus::Lamp(LampStatus {
                    on: true,
                    intensity: 0.5
                })),
                message: None,
            },
            "the switch is announced though the lamp stays idle"
        );
        let busy = next().await;
        assert!(
            matches!(busy, Event::DeviceState { ref device, state: DeviceState::Busy, .. } if device == "lamp")
        );
        socket.close(None).await.unwrap();
        server.abort();
    }
}
