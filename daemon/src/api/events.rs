//! `GET /api/v1/events`: a WebSocket streaming every `Event` as a JSON text message.

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use lumitexel_protocol::{ErrorBody, Event};
use tokio::sync::broadcast::{Receiver, error::RecvError};

use super::AppState;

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
