//! Progress of the long phases of a command (lowering, compilation, the solve's phases,
//! learning episodes), written to stderr only.
//!
//! Input: the `--progress` and `--quiet` flags ([`ProgressArgs`]) and the reports of the work:
//! stage starts and ends ([`Reporter::stage`]), the solver's [`Progress`] callback
//! ([`Reporter::solve_callback`]) and episodes done ([`Reporter::episode`]). Output: on a
//! terminal an indicatif spinner (the default; `--quiet` turns it off); elsewhere, only with
//! `--progress`, plain lines `progress: ...`: one at each stage's start and end (with its
//! seconds), one at the first report of each solver phase and of learning, then at most one
//! every [`INTERVAL`], and one when a phase ends. Invariants: stdout is never written; a
//! failure to write stderr is ignored; the lines that do not depend on the clock (stage
//! starts and ends, phase starts and ends) are always written in plain mode, so that a test
//! never depends on wall-clock speed. `--progress` and `--quiet` together are a usage error
//! (clap, exit 2).

use crate::output;
use hybridc_runtime::{Phase, Progress, ProgressCallback};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Least time between two plain lines of one phase.
pub const INTERVAL: Duration = Duration::from_secs(2);

/// Sweeps of the recent window whose residuals estimate the rate of convergence.
const WINDOW: usize = 10;

/// The flags of a command that does long work.
#[derive(clap::Args, Clone, Copy, Default)]
pub struct ProgressArgs {
    /// Report progress on stderr; where stderr is not a terminal, as plain `progress:` lines
    /// (on a terminal a progress bar is shown without this flag).
    #[arg(long, conflicts_with = "quiet")]
    progress: bool,
    /// Write no progress (no bar, no `progress:` lines).
    #[arg(long)]
    quiet: bool,
}

/// How progress is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    Off,
    Bar,
    Plain,
}

impl ProgressArgs {
    fn mode(self) -> Mode {
        if self.quiet {
            Mode::Off
        } else if output::stderr_is_terminal() {
            Mode::Bar
        } else if self.progress {
            Mode::Plain
        } else {
            Mode::Off
        }
    }

    /// The reporter these flags ask for.
    pub fn reporter(self) -> Reporter {
        let mode = self.mode();
        let bar = (mode == Mode::Bar).then(|| {
            let bar = indicatif::ProgressBar::new_spinner();
            // Shown only when the work lasts long enough to be worth a bar.
            bar.enable_steady_tick(Duration::from_millis(1000));
            bar
        });
        Reporter {
            mode,
            bar,
            state: Arc::new(Mutex::new(State::default())),
        }
    }
}

/// What the plain form remembers between reports.
#[derive(Default)]
struct State {
    /// The phase of the last report and its last line, not yet written when `pending`.
    phase: Option<String>,
    last: String,
    pending: bool,
    written: Option<Instant>,
    /// The solver's phase of the last report and the residuals of its recent sweeps.
    solver_phase: Option<Phase>,
    residuals: Vec<f64>,
}

/// Where a command sends its progress; cheap to clone into callbacks.
#[derive(Clone)]
pub struct Reporter {
    mode: Mode,
    bar: Option<indicatif::ProgressBar>,
    state: Arc<Mutex<State>>,
}

impl Reporter {
    /// A reporter that writes nothing (for work whose progress another report covers).
    pub fn off() -> Reporter {
        ProgressArgs {
            progress: false,
            quiet: true,
        }
        .reporter()
    }

    /// Runs one stage of the work (`lowering`, `compilation`), with a line at its start and
    /// one at its end with its seconds.
    pub fn stage<T>(&self, name: &str, work: impl FnOnce() -> T) -> T {
        self.stage_when(true, name, work)
    }

    /// [`Reporter::stage`] when `when` holds; else the work alone, unreported (a stage that
    /// does nothing for this model, as the behaviors' macro models of a model without any).
    pub fn stage_when<T>(&self, when: bool, name: &str, work: impl FnOnce() -> T) -> T {
        if !when {
            return work();
        }
        self.finish();
        self.message(&format!("{name} started"));
        let t = Instant::now();
        let out = work();
        let s = t.elapsed().as_secs_f64();
        self.message(&format!("{name} done in {s:.3} s"));
        out
    }

    /// A callback for [`hybridc_runtime::SolveOptions::progress`], or `None` when progress is
    /// off.
    pub fn solve_callback(&self) -> Option<ProgressCallback> {
        if self.mode == Mode::Off {
            return None;
        }
        let me = self.clone();
        Some(Arc::new(move |p: &Progress| me.solver(p)))
    }

    /// Reports `done` of `total` learning episodes.
    pub fn episode(&self, done: u64, total: u64) {
        if self.mode == Mode::Off {
            return;
        }
        let line = format!("learning episode {done} of {total}");
        self.phase_report("learning", line, done, done == total);
    }

    /// Ends the current phase: its last line is written if it has not been, and the bar is
    /// cleared.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.set_message("");
        }
        if self.mode != Mode::Plain {
            return;
        }
        let mut st = self.lock();
        if st.pending {
            write_line(&format!("{} (phase done)", st.last));
        }
        *st = State::default();
    }

    /// Clears the bar for good (at the end of the command's long work).
    pub fn close(&self) {
        self.finish();
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn solver(&self, p: &Progress) {
        let left = {
            let mut st = self.lock();
            if st.solver_phase != Some(p.phase) {
                st.residuals.clear();
                st.solver_phase = Some(p.phase);
            }
            st.residuals.push(p.residual);
            let n = st.residuals.len();
            if n > WINDOW + 1 {
                st.residuals.drain(..n - WINDOW - 1);
            }
            sweeps_left(&st.residuals, p.tolerance)
        };
        let step = if p.phase == Phase::PolicyImprovement {
            "step"
        } else {
            "sweep"
        };
        let mut line = format!(
            "{} {step} {}, residual {:.1e}",
            phase_name(p.phase),
            p.iteration,
            p.residual
        );
        if let Some(left) = left.filter(|_| p.phase != Phase::PolicyImprovement) {
            line.push_str(&format!(", ~{left} sweeps left"));
        }
        // Policy iteration alternates evaluation and improvement: one phase of the lines (a
        // line at each improvement step would be one per alternation).
        let (key, count) = match p.phase {
            Phase::PolicyEvaluation => ("policy iteration", 0),
            Phase::PolicyImprovement => ("policy iteration", p.iteration),
            _ => (phase_name(p.phase), p.iteration),
        };
        self.phase_report(key, line, count, false);
    }

    /// The `count`-th report of a phase: written in plain mode when the phase is new, when
    /// `last`, when `count` is a power of ten from 10, or when [`INTERVAL`] has passed since
    /// the last line.
    fn phase_report(&self, phase: &str, line: String, count: u64, last: bool) {
        if let Some(bar) = &self.bar {
            bar.set_message(line);
            bar.tick();
            return;
        }
        let mut st = self.lock();
        let new = st.phase.as_deref() != Some(phase);
        if new && st.pending {
            write_line(&format!("{} (phase done)", st.last));
        }
        let due = st.written.is_none_or(|t| t.elapsed() >= INTERVAL);
        if new || last || due || milestone(count) {
            write_line(&line);
            st.written = Some(Instant::now());
            st.pending = false;
        } else {
            st.pending = true;
        }
        if new {
            st.phase = Some(phase.to_string());
        }
        st.last = line;
    }

    /// A line outside any phase (a stage's start or end).
    fn message(&self, text: &str) {
        match self.mode {
            Mode::Off => {}
            Mode::Bar => {
                if let Some(bar) = &self.bar {
                    bar.set_message(text.to_string());
                    bar.tick();
                }
            }
            Mode::Plain => write_line(text),
        }
    }
}

/// True for 10, 100, 1000, ...: counts at which a line is written whatever the clock says.
fn milestone(count: u64) -> bool {
    let mut c = count;
    while c >= 10 && c.is_multiple_of(10) {
        c /= 10;
    }
    count >= 10 && c == 1
}

fn write_line(text: &str) {
    output::stderr(&format!("progress: {text}\n"));
}

/// The name of a solver phase in progress lines.
fn phase_name(p: Phase) -> &'static str {
    match p {
        Phase::ValueIteration => "value iteration",
        Phase::WarmStart => "warm start",
        Phase::PolicyEvaluation => "policy evaluation",
        Phase::PolicyImprovement => "policy improvement",
        Phase::IntervalIteration => "interval iteration",
        Phase::FeasibleSet => "feasible set",
        Phase::FastMarching => "fast marching",
    }
}

/// The sweeps left until the residual reaches `tolerance`, estimated from the recent
/// residuals where they fall geometrically (none above the first of the window, the last
/// below it): with the mean rate `q = (last / first)^(1 / sweeps)` of the window,
/// `ln(tolerance / last) / ln(q)`. `None` when the window is too short, not falling, or
/// already within the tolerance.
fn sweeps_left(recent: &[f64], tolerance: f64) -> Option<u64> {
    if recent.len() < 3 || tolerance.is_nan() || tolerance <= 0.0 {
        return None;
    }
    let (first, last) = (recent[0], recent[recent.len() - 1]);
    let bounded = recent
        .iter()
        .all(|r| r.is_finite() && *r > 0.0 && *r <= first);
    if !bounded || last >= first || last <= tolerance {
        return None;
    }
    let q = (last / first).powf(1.0 / (recent.len() - 1) as f64);
    let left = ((tolerance / last).ln() / q.ln()).ceil();
    (left.is_finite() && (0.0..1e12).contains(&left)).then_some(left as u64)
}

#[cfg(test)]
mod tests {
    use super::{milestone, sweeps_left};

    #[test]
    fn milestones_are_powers_of_ten() {
        let m: Vec<u64> = (0..=10_000).filter(|c| milestone(*c)).collect();
        assert_eq!(m, vec![10, 100, 1000, 10_000]);
    }

    #[test]
    fn geometric_residuals_give_the_sweeps_left() {
        let r: Vec<f64> = (0..5).map(|k| 0.5f64.powi(k)).collect();
        // 0.0625 halves to 1e-3 after ln(1e-3/0.0625)/ln(0.5) = 5.97 sweeps.
        assert_eq!(sweeps_left(&r, 1e-3), Some(6));
    }

    #[test]
    fn no_estimate_where_not_falling_or_done() {
        assert_eq!(sweeps_left(&[1.0, 2.0, 0.5], 1e-3), None);
        assert_eq!(sweeps_left(&[1.0, 1.0, 1.0], 1e-3), None);
        assert_eq!(sweeps_left(&[1.0, 0.5], 1e-3), None);
        assert_eq!(sweeps_left(&[1.0, 0.5, 1e-4], 1e-3), None);
    }
}
