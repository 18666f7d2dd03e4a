//! The operator prompt queue: prompts a person answers over the API (`/api/v1/prompts`, later
//! a session's `/prompt`). `ask` blocks the asking thread (a device's prompt thread or actor),
//! never the async runtime; answers arrive from handlers without blocking.

use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use lumitexel_drivers::{DeviceError, DeviceErrorKind, Operator, OperatorAnswer, OperatorRequest};
use lumitexel_protocol::{Event, Prompt, PromptClosed, PromptOutcome, PromptPlacement};
use tokio::sync::broadcast;

use crate::actor::lock;

/// Why an answer was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PromptError {
    #[error("no open prompt `{id}`; open prompts: {open}")]
    NotFound { id: String, open: String },
}

/// An open prompt and the way to its asker.
struct Open {
    prompt: Prompt,
    reply: mpsc::Sender<OperatorAnswer>,
}

/// Every open prompt of the daemon, in the order they opened.
pub struct PromptQueue {
    open: Mutex<Vec<Open>>,
    /// Manual axes a session's placement prompt already had put in place, with where:
    /// each answers the axis's own move there once, without a second prompt.
    placed: Mutex<Vec<(String, f64)>>,
    events: broadcast::Sender<Event>,
}

impl PromptQueue {
    pub fn new(events: broadcast::Sender<Event>) -> Self {
        Self {
            open: Mutex::new(Vec::new()),
            placed: Mutex::new(Vec::new()),
            events,
        }
    }

    /// An operator whose prompts go to this queue, tagged with `session` where one asks.
    pub fn operator(self: &Arc<Self>, session: Option<String>) -> Arc<dyn Operator> {
        Arc::new(PromptOperator {
            queue: self.clone(),
            session,
        })
    }

    /// The open prompts, oldest first; with `session`, only that session's.
    pub fn pending(&self, session: Option<&str>) -> Vec<Prompt> {
        lock(&self.open)
            .iter()
            .filter(|o| session.is_none() || o.prompt.session.as_deref() == session)
            .map(|o| o.prompt.clone())
            .collect()
    }

    /// The open prompt `id`.
    pub fn get(&self, id: &str) -> Result<Prompt, PromptError> {
        let open = lock(&self.open);
        open.iter()
            .find(|o| o.prompt.id == id)
            .map(|o| o.prompt.clone())
            .ok_or_else(|| not_found(id, &open))
    }

    /// Answer the open prompt `id`; its asker wakes with `answer`.
    pub fn answer(&self, id: &str, answer: OperatorAnswer) -> Result<PromptClosed, PromptError> {
        let entry = {
            let mut open = lock(&self.open);
            let index = open
                .iter()
                .position(|o| o.prompt.id == id)
                .ok_or_else(|| not_found(id, &open))?;
            open.remove(index)
        };
        let (outcome, reported_position) = match answer {
            OperatorAnswer::Done { reported } => (PromptOutcome::Done, reported),
            OperatorAnswer::Cancelled => (PromptOutcome::Cancelled, None),
        };
        let _ = entry.reply.send(answer);
        Ok(self.closed(&entry.prompt, outcome, reported_position))
    }

    /// Open a prompt for `request` and wait up to `timeout` for its answer.
    pub fn ask(
        &self,
        session: Option<&str>,
        request: &OperatorRequest,
        timeout: Duration,
    ) -> Result<OperatorAnswer, DeviceError> {
        self.ask_placing(session, request, None, timeout)
    }

    /// Open a prompt for `request` that carries a session's view placement (with its two
    /// previews) and wait up to `timeout` for its answer.
    pub fn ask_placing(
        &self,
        session: Option<&str>,
        request: &OperatorRequest,
        placement: Option<PromptPlacement>,
        timeout: Duration,
    ) -> Result<OperatorAnswer, DeviceError> {
        let device = request.device.as_deref().unwrap_or("operator");
        if self.answered_by_placement(request) {
            tracing::debug!(device, "placed by the session's placement prompt");
            return Ok(OperatorAnswer::Done { reported: None });
        }
        let (reply, answer) = mpsc::channel();
        let prompt = Prompt {
            id: request.id.clone(),
            message: request.message.clone(),
            device: request.device.clone(),
            target: request.target,
            session: session.map(str::to_owned),
            placement,
            created_unix_ms: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_millis() as u64),
            timeout_s: timeout.as_secs_f64(),
        };
        {
            let mut open = lock(&self.open);
            if open.iter().any(|o| o.prompt.id == request.id) {
                return Err(DeviceError::new(
                    DeviceErrorKind::Busy,
                    device,
                    format!("prompt `{}` is already open", request.id),
                ));
            }
            open.push(Open {
                prompt: prompt.clone(),
                reply,
            });
        }
        tracing::info!(prompt = %prompt.id, device, "operator prompt: {}", prompt.message);
        let _ = self.events.send(Event::PromptOpened {
            prompt: prompt.clone(),
        });
        match answer.recv_timeout(timeout) {
            Ok(answer) => Ok(answer),
            // Withdrawn: the sender was dropped with the prompt.
            Err(mpsc::RecvTimeoutError::Disconnected) => Ok(OperatorAnswer::Cancelled),
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if !self.remove(&prompt.id) {
                    // Answered just as the time ran out: the answer is in the channel.
                    return Ok(answer.try_recv().unwrap_or(OperatorAnswer::Cancelled));
                }
                self.closed(&prompt, PromptOutcome::TimedOut, None);
                Err(DeviceError::new(
                    DeviceErrorKind::Timeout,
                    device,
                    format!(
                        "nobody answered prompt `{}` ({}) within {:.1} s; answer at POST /api/v1/prompts/{}, or raise `prompt_timeout_s`",
                        prompt.id, prompt.message, prompt.timeout_s, prompt.id
                    ),
                ))
            }
        }
    }

    /// A person confirmed `device` at `target` (API units) in a placement prompt: its own
    /// move there is answered once, at once; `forget_placed` drops what was not used.
    pub fn already_placed(&self, device: &str, target: f64) {
        let mut placed = lock(&self.placed);
        placed.retain(|(d, _)| d != device);
        placed.push((device.to_owned(), target));
    }

    /// Drop the placements `already_placed` left for `devices` that no move used.
    pub fn forget_placed(&self, devices: &[&str]) {
        lock(&self.placed).retain(|(d, _)| !devices.contains(&d.as_str()));
    }

    /// Whether `request` moves a device to where a placement prompt already put it (used up).
    fn answered_by_placement(&self, request: &OperatorRequest) -> bool {
        let (Some(device), Some(target)) = (request.device.as_deref(), request.target) else {
            return false;
        };
        let mut placed = lock(&self.placed);
        let before = placed.len();
        placed.retain(|(d, t)| !(d == device && (t - target).abs() <= 1e-9));
        placed.len() != before
    }

    /// Take back the open prompt `id`; its asker wakes with `Cancelled`.
    pub fn withdraw(&self, id: &str) {
        let entry = {
            let mut open = lock(&self.open);
            open.iter()
                .position(|o| o.prompt.id == id)
                .map(|i| open.remove(i))
        };
        if let Some(entry) = entry {
            self.closed(&entry.prompt, PromptOutcome::Withdrawn, None);
        }
    }

    fn remove(&self, id: &str) -> bool {
        let mut open = lock(&self.open);
        let before = open.len();
        open.retain(|o| o.prompt.id != id);
        open.len() != before
    }

    fn closed(
        &self,
        prompt: &Prompt,
        outcome: PromptOutcome,
        reported_position: Option<f64>,
    ) -> PromptClosed {
        let closed = PromptClosed {
            id: prompt.id.clone(),
            device: prompt.device.clone(),
            session: prompt.session.clone(),
            outcome,
            reported_position,
        };
        tracing::info!(prompt = %prompt.id, ?outcome, "operator prompt closed");
        let _ = self.events.send(Event::PromptClosed {
            closed: closed.clone(),
        });
        closed
    }
}

fn not_found(id: &str, open: &[Open]) -> PromptError {
    let ids: Vec<&str> = open.iter().map(|o| o.prompt.id.as_str()).collect();
    PromptError::NotFound {
        id: id.to_owned(),
        open: if ids.is_empty() {
            "none".to_owned()
        } else {
            ids.join(", ")
        },
    }
}

/// The `Operator` the manual driver asks: a person answering over the API.
struct PromptOperator {
    queue: Arc<PromptQueue>,
    session: Option<String>,
}

impl Operator for PromptOperator {
    fn ask(
        &self,
        request: &OperatorRequest,
        timeout: Duration,
    ) -> Result<OperatorAnswer, DeviceError> {
        self.queue.ask(self.session.as_deref(), request, timeout)
    }

    fn withdraw(&self, id: &str) {
        self.queue.withdraw(id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(id: &str) -> OperatorRequest {
        OperatorRequest {
            id: id.into(),
            message: "turn `t` to 40.0°".into(),
            device: Some("t".into()),
            target: Some(0.7),
        }
    }

    fn queue() -> (Arc<PromptQueue>, broadcast::Receiver<Event>) {
        let (events, rx) = broadcast::channel(16);
        (Arc::new(PromptQueue::new(events)), rx)
    }

    /// Ask on a thread of its own, as devices do, once the prompt is listed.
    fn ask_in_background(
        queue: &Arc<PromptQueue>,
        id: &str,
        session: Option<&'static str>,
        timeout: Duration,
    ) -> std::thread::JoinHandle<Result<OperatorAnswer, DeviceError>> {
        let (q, r) = (queue.clone(), request(id));
        let asking = std::thread::spawn(move || q.ask(session, &r, timeout));
        while queue.get(id).is_err() {
            std::thread::yield_now();
        }
        asking
    }

    #[test]
    fn a_placement_already_confirmed_answers_the_axis_once_and_only_there() {
        let (queue, _events) = queue();
        let quick = Duration::from_millis(50);
        queue.already_placed("t", 0.7);
        let other = OperatorRequest {
            target: Some(0.8),
            ..request("t-0")
        };
        // Another target is asked (and, unanswered, times out).
        assert!(queue.ask(None, &other, quick).is_err());
        assert_eq!(
            queue.ask(None, &request("t-1"), quick).unwrap(),
            OperatorAnswer::Done { reported: None }
        );
        assert!(queue.pending(None).is_empty());
        // Used up: the same move again is a prompt.
        assert!(queue.ask(None, &request("t-2"), quick).is_err());
        queue.already_placed("t", 0.7);
        queue.forget_placed(&["t"]);
        assert!(queue.ask(None, &request("t-3"), quick).is_err());
    }

    #[test]
    fn an_answer_wakes_the_asker_and_both_ends_are_announced() {
        let (queue, mut events) = queue();
        let asking = ask_in_background(&queue, "t-1", Some("s1"), Duration::from_secs(30));
        assert_eq!(queue.pending(None).len(), 1);
        assert_eq!(queue.pending(Some("s1"))[0].target, Some(0.7));
        assert!(queue.pending(Some("s2")).is_empty());
        let closed = queue
            .answer(
                "t-1",
                OperatorAnswer::Done {
                    reported: Some(0.71),
                },
            )
            .unwrap();
        assert_eq!(closed.outcome, PromptOutcome::Done);
        assert_eq!(
            asking.join().unwrap().unwrap(),
            OperatorAnswer::Done {
                reported: Some(0.71)
            }
        );
        assert!(matches!(events.try_recv(), Ok(Event::PromptOpened { .. })));
        assert!(
            matches!(events.try_recv(), Ok(Event::PromptClosed { closed }) if closed.reported_position == Some(0.71))
        );
        assert_eq!(
            queue.answer("t-1", OperatorAnswer::Cancelled).unwrap_err(),
            PromptError::NotFound {
                id: "t-1".into(),
                open: "none".into()
            }
        );
    }

    #[test]
    fn timeouts_name_the_device_and_withdrawals_cancel() {
        let (queue, _events) = queue();
        let err = queue
            .ask(None, &request("t-2"), Duration::from_millis(20))
            .unwrap_err();
        assert_eq!(
            (err.kind, err.device.as_str()),
            (DeviceErrorKind::Timeout, "t")
        );
        assert!(err.message.contains("t-2"), "{err}");
        assert!(queue.pending(None).is_empty(), "a timed-out prompt is gone");

        let asking = ask_in_background(&queue, "t-3", None, Duration::from_secs(30));
        queue.withdraw("t-3");
        assert_eq!(asking.join().unwrap().unwrap(), OperatorAnswer::Cancelled);
        assert!(queue.pending(None).is_empty());
    }
}
