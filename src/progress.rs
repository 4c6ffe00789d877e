//! Progress bars (indicatif) in one style: rate and ETA. On a terminal they redraw in place; where
//! stderr is a file or pipe (a SLURM log, `nohup`), they print a plain line at the start and then
//! at most every [`LOG_EVERY`].

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle, TermLike};
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often a bar writes a line where stderr is not a terminal.
pub const LOG_EVERY: Duration = Duration::from_secs(30);

/// Whether stderr is a terminal (bars redraw in place) or a log (bars print lines).
pub fn on_terminal() -> bool {
    std::io::stderr().is_terminal()
}

/// A bar over `len` units of `unit` (e.g. "episodes", "steps"), labelled `prefix`.
pub fn bar(len: u64, prefix: &str, unit: &str) -> ProgressBar {
    let (bar, template) = match on_terminal() {
        true => (
            ProgressBar::new(len),
            format!(
                "{{prefix:>18}} [{{bar:30}}] {{pos}}/{{len}} {unit}  {{per_sec}}  ETA {{eta}}  {{msg}}"
            ),
        ),
        false => (
            ProgressBar::with_draw_target(
                Some(len),
                ProgressDrawTarget::term_like_with_hz(Box::new(LogLines::default()), 1),
            ),
            format!("{{prefix}}: {{pos}}/{{len}} {unit}, {{per_sec}}, ETA {{eta}}  {{msg}}"),
        ),
    };
    bar.set_style(
        ProgressStyle::with_template(&template)
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(prefix.to_string());
    bar
}

/// A "terminal" that turns redraws into log lines, one per [`LOG_EVERY`] at most.
#[derive(Debug, Default)]
struct LogLines {
    last: Mutex<Option<Instant>>,
}

impl TermLike for LogLines {
    fn width(&self) -> u16 {
        160
    }

    fn move_cursor_up(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn move_cursor_down(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn move_cursor_right(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn move_cursor_left(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn write_line(&self, line: &str) -> std::io::Result<()> {
        let line = line.trim_end();
        if line.is_empty() {
            return Ok(());
        }
        let mut last = self.last.lock().expect("not poisoned");
        if last.is_some_and(|t| t.elapsed() < LOG_EVERY) {
            return Ok(());
        }
        *last = Some(Instant::now());
        eprintln!("{line}");
        Ok(())
    }

    fn write_str(&self, text: &str) -> std::io::Result<()> {
        self.write_line(text)
    }

    fn clear_line(&self) -> std::io::Result<()> {
        Ok(())
    }

    fn flush(&self) -> std::io::Result<()> {
        Ok(())
    }
}
