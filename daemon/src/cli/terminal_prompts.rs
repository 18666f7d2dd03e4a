//! Operator prompts asked on the terminal: each prompt's message on standard error, its answer
//! a line on standard input (Enter for done, `cancel` to cancel; the end of the input cancels
//! every prompt). Standard input is read on a thread of its own, so a prompt that times out or
//! is withdrawn never leaves the command waiting for a key.

use std::collections::VecDeque;

use lumitexel_daemon::prompts::PromptQueue;
use lumitexel_drivers::OperatorAnswer;
use lumitexel_protocol::{Prompt, PromptClosed};
use tokio::sync::mpsc;

/// The prompts open on the terminal, oldest first, and the lines typed in answer.
#[derive(Default)]
pub struct TerminalPrompts {
    waiting: VecDeque<Prompt>,
    lines: Option<mpsc::UnboundedReceiver<String>>,
}

impl TerminalPrompts {
    /// Whether a prompt waits for its answer.
    pub fn waiting(&self) -> bool {
        !self.waiting.is_empty()
    }

    /// A prompt opened: shown now, or once those before it are answered.
    pub fn opened(&mut self, prompt: Prompt) {
        if self.waiting.is_empty() {
            show(&prompt);
        }
        self.waiting.push_back(prompt);
    }

    /// A prompt closed elsewhere (timed out, withdrawn, answered over the API).
    pub fn closed(&mut self, closed: &PromptClosed) {
        let Some(index) = self.waiting.iter().position(|p| p.id == closed.id) else {
            return;
        };
        self.waiting.remove(index);
        if index == 0 {
            eprintln!("prompt `{}` closed: {:?}", closed.id, closed.outcome);
            if let Some(next) = self.waiting.front() {
                show(next);
            }
        }
    }

    /// The next line typed, `None` at the end of the input.
    pub async fn next_line(&mut self) -> Option<String> {
        self.lines.get_or_insert_with(read_stdin).recv().await
    }

    /// Answer the oldest prompt with `line` and show the next one.
    pub fn answer(&mut self, prompts: &PromptQueue, line: Option<String>) {
        let Some(prompt) = self.waiting.pop_front() else {
            return;
        };
        let answer = match line.as_deref().map(str::trim) {
            Some("cancel") | None => OperatorAnswer::Cancelled,
            Some(_) => OperatorAnswer::Done { reported: None },
        };
        if let Err(e) = prompts.answer(&prompt.id, answer) {
            tracing::warn!("prompt `{}`: {e}", prompt.id);
        }
        if let Some(next) = self.waiting.front() {
            show(next);
        }
    }
}

fn show(prompt: &Prompt) {
    eprintln!("{}", prompt.message);
    eprintln!("  press Enter when done, or type cancel and Enter");
}

/// Lines of standard input from a thread of their own.
fn read_stdin() -> mpsc::UnboundedReceiver<String> {
    let (lines, received) = mpsc::unbounded_channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lines().map_while(Result::ok) {
            if lines.send(line).is_err() {
                break;
            }
        }
    });
    received
}
