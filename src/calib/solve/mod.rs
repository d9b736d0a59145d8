//! Stage 2 solvers for the bounded least-squares problems of eqs. (3.10) and (3.13).
//!
//! Both work on the normal equations `H = J^T J`, `g = J^T r` that a `LeastSquares` problem
//! accumulates, with Moré's column scaling `D = sqrt(diag H)` (kept at its running maximum) so
//! millimetres and radians are comparable, and an active set for the box Omega: a variable on a
//! bound whose gradient points outward is held there, and a step that would leave the box is
//! re-solved with the variables it pushes out held at their bounds (`step`). Both run the same
//! skeleton (`driver`) and differ only in how they propose a step and adapt its size.
//! Not converging is an outcome (`Termination`), never an error.

pub mod anneal;
mod driver;
pub mod lm;
mod problem;
mod state;
mod step;
pub mod tr;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

pub(crate) use state::Linearised;

use super::{Error, refuse};

/// A nonlinear least-squares problem `min 0.5 |r(x)|^2` seen through its normal equations.
pub trait LeastSquares {
    /// Number of variables.
    fn dim(&self) -> usize;
    /// Number of residuals.
    fn residual_count(&self) -> usize;
    /// `0.5 * sum r^2` at `x`.
    fn cost(&mut self, x: &[f64]) -> f64;
    /// Cost at `x`, with `J^T J` (row-major, dim x dim) and `J^T r` written into the buffers.
    fn normal(&mut self, x: &[f64], jtj: &mut [f64], jtr: &mut [f64]) -> f64;
}

/// Which Stage 2 method to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverKind {
    TrustRegion,
    LevenbergMarquardt,
}

impl SolverKind {
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "tr" | "trust-region" => Some(SolverKind::TrustRegion),
            "lm" | "levenberg-marquardt" => Some(SolverKind::LevenbergMarquardt),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            SolverKind::TrustRegion => "tr",
            SolverKind::LevenbergMarquardt => "lm",
        }
    }
}

/// Tolerances and the trust-region constants of §3.4.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub max_iterations: usize,
    /// Stop when the (predicted or actual) relative cost decrease falls below this and the
    /// model can gain no more than this fraction of the cost anywhere in the box.
    pub ftol: f64,
    /// Stop when the scaled step (or the trust radius) is this small relative to the scaled
    /// point; after an accepted step only if the model, too, has nothing left to gain.
    pub xtol: f64,
    /// Stop when the scaled projected gradient is this small relative to the cost.
    pub gtol: f64,
    pub eta1: f64,
    pub eta2: f64,
    pub gamma1: f64,
    pub gamma2: f64,
    /// Build the normal equations at each trial point at once, in both methods (saves a pass
    /// when steps are mostly accepted, as in Stage 2; Stage 1's far starts reject more, so it
    /// turns this off).
    pub linearise_trials: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            max_iterations: 200,
            ftol: 1e-12,
            xtol: 1e-12,
            gtol: 1e-12,
            eta1: 0.25,
            eta2: 0.75,
            gamma1: 0.5,
            gamma2: 2.0,
            linearise_trials: true,
        }
    }
}

impl Settings {
    /// Validated constructor for the trust-region constants (`0 < eta1 < 0.5 < eta2 <= 1`,
    /// `0 < gamma1 < 1 < gamma2`).
    pub fn with_constants(eta1: f64, eta2: f64, gamma1: f64, gamma2: f64) -> Result<Self, Error> {
        if !(0.0 < eta1 && eta1 < 0.5 && 0.5 < eta2 && eta2 <= 1.0) {
            return Err(refuse(format!(
                "need 0 < eta1 < 0.5 < eta2 <= 1, got {eta1}, {eta2}"
            )));
        }
        if !(0.0 < gamma1 && gamma1 < 1.0 && 1.0 < gamma2) {
            return Err(refuse(format!(
                "need 0 < gamma1 < 1 < gamma2, got {gamma1}, {gamma2}"
            )));
        }
        Ok(Settings {
            eta1,
            eta2,
            gamma1,
            gamma2,
            ..Default::default()
        })
    }

    pub fn with_linearised_trials(mut self, on: bool) -> Self {
        self.linearise_trials = on;
        self
    }

    pub fn with_max_iterations(mut self, n: usize) -> Self {
        self.max_iterations = n.max(1);
        self
    }
}

/// Why a solve stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    CostTolerance,
    StepTolerance,
    GradientTolerance,
    ZeroResidual,
    MaxIterations,
    Cancelled,
    NonFinite,
}

impl Termination {
    pub fn as_str(self) -> &'static str {
        match self {
            Termination::CostTolerance => "cost_tolerance",
            Termination::StepTolerance => "step_tolerance",
            Termination::GradientTolerance => "gradient_tolerance",
            Termination::ZeroResidual => "zero_residual",
            Termination::MaxIterations => "max_iterations",
            Termination::Cancelled => "cancelled",
            Termination::NonFinite => "non_finite",
        }
    }

    pub fn converged(self) -> bool {
        matches!(
            self,
            Termination::CostTolerance
                | Termination::StepTolerance
                | Termination::GradientTolerance
                | Termination::ZeroResidual
        )
    }
}

/// The outcome of one solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub x: Vec<f64>,
    /// `0.5 * sum r^2` at `x`.
    pub cost: f64,
    /// Accepted steps.
    pub iterations: usize,
    /// Objective evaluations (each normal-equation build counts once too).
    pub evaluations: usize,
    pub termination: Termination,
    /// Cost after each accepted step, starting with the initial cost.
    pub cost_history: Vec<f64>,
}

/// Box bounds on the variables.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl Bounds {
    pub fn clamp(&self, x: &mut [f64]) {
        for (k, v) in x.iter_mut().enumerate() {
            *v = v.clamp(self.lower[k], self.upper[k]);
        }
    }

    /// Indices of variables at a bound (within a relative margin).
    pub fn at_bound(&self, x: &[f64]) -> Vec<bool> {
        x.iter()
            .enumerate()
            .map(|(k, v)| {
                let w = (self.upper[k] - self.lower[k]).abs().max(1e-300);
                (v - self.lower[k]).abs() <= 1e-9 * w || (self.upper[k] - v).abs() <= 1e-9 * w
            })
            .collect()
    }
}

/// How a caller follows and stops the work: cooperative cancellation, the job's time limit and
/// a progress callback. The stop is checked once per iteration of every solver and between the
/// passes over the data that follow a solve (rank check, summaries, covariance, validation),
/// and, under [`Control::watch`], inside each pass too: the objective reads its [`Interrupt`]
/// every block of rows, so a stop is seen within a block (tens of milliseconds) however large
/// the data. `progress` is told the share of the work done (0..1) by the work that reports it
/// (Stage 1's starts, the automatic choice's candidates, a plan's steps).
#[derive(Default, Clone, Copy)]
pub struct Control<'a> {
    pub cancel: Option<&'a AtomicBool>,
    /// Past this instant the work stops as if cancelled, and reports `Stop::TimeLimit`.
    pub deadline: Option<Instant>,
    pub progress: Option<&'a (dyn Fn(f64) + Sync)>,
    /// Set while a [`Control::watch`] runs: what the passes over the data read.
    interrupt: Option<&'a Interrupt>,
}

impl std::fmt::Debug for Control<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Control")
            .field("cancel", &self.cancel)
            .field("deadline", &self.deadline)
            .field("progress", &self.progress.is_some())
            .field("interrupt", &self.interrupt)
            .finish()
    }
}

/// A stop as a pass over the data sees it: the deadline, and a flag that a watcher sets once
/// the caller's cancel flag is (the cancel flag is borrowed by the caller; the flag is shared
/// with the objective, which outlives no borrow). Cloned into every `Problem` of the work.
#[derive(Debug, Default, Clone)]
pub struct Interrupt {
    flag: Option<Arc<AtomicBool>>,
    deadline: Option<Instant>,
}

impl Interrupt {
    /// Whether the pass must stop: it then returns at once with a non-finite result, and the
    /// caller's next check of its `Control` reports the stop.
    pub fn is_set(&self) -> bool {
        self.flag
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
            || self.deadline.is_some_and(|d| Instant::now() >= d)
    }
}

/// How often a watcher looks at the caller's cancel flag.
const WATCH_PERIOD: Duration = Duration::from_millis(5);

/// Why work was stopped from outside.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Stop {
    /// The caller's cancel flag was set.
    #[error("cancelled")]
    Cancelled,
    /// The caller's deadline passed.
    #[error("time limit: the work ran past its deadline")]
    TimeLimit,
}

impl<'a> Control<'a> {
    pub fn new(cancel: Option<&'a AtomicBool>, deadline: Option<Instant>) -> Self {
        Control {
            cancel,
            deadline,
            progress: None,
            interrupt: None,
        }
    }

    /// This control, reporting progress to `progress` instead.
    pub fn with_progress<'b>(self, progress: &'b (dyn Fn(f64) + Sync)) -> Control<'b>
    where
        'a: 'b,
    {
        Control {
            progress: Some(progress),
            ..self
        }
    }

    /// This control, stopping at `deadline` too (the earlier of the two).
    pub fn until(self, deadline: Option<Instant>) -> Self {
        Control {
            deadline: match (self.deadline, deadline) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            },
            ..self
        }
    }

    /// This control, reporting no progress (for work inside a step that reports its own).
    pub fn without_progress(self) -> Self {
        Control {
            progress: None,
            ..self
        }
    }

    /// Tells the caller the share of the work done (0..1).
    pub fn report(&self, done: f64) {
        if let Some(p) = self.progress {
            p(done);
        }
    }

    /// The interrupt the passes over the data read (one that never fires outside a watch).
    pub fn interrupt(&self) -> Interrupt {
        self.interrupt.cloned().unwrap_or_default()
    }

    /// Runs `work` with this control and an [`Interrupt`] that fires once it says stop: the
    /// deadline directly, a cancel by a scoped watcher thread that polls the flag every
    /// `WATCH_PERIOD` (only when there is a cancel flag, and ended with `work`). Inside a watch
    /// already, `work` runs with this control as it is.
    pub fn watch<R>(self, work: impl FnOnce(Control<'_>) -> R) -> R {
        if self.interrupt.is_some() {
            return work(self);
        }
        let Some(cancel) = self.cancel else {
            let interrupt = Interrupt {
                flag: None,
                deadline: self.deadline,
            };
            return work(Control {
                interrupt: Some(&interrupt),
                ..self
            });
        };
        let flag = Arc::new(AtomicBool::new(false));
        let interrupt = Interrupt {
            flag: Some(flag.clone()),
            deadline: self.deadline,
        };
        let done = AtomicBool::new(false);
        std::thread::scope(|s| {
            let watcher = s.spawn(|| {
                while !done.load(Ordering::Relaxed) {
                    if cancel.load(Ordering::Relaxed) {
                        flag.store(true, Ordering::Relaxed);
                        return;
                    }
                    std::thread::park_timeout(WATCH_PERIOD);
                }
            });
            let out = work(Control {
                interrupt: Some(&interrupt),
                ..self
            });
            done.store(true, Ordering::Relaxed);
            watcher.thread().unpark();
            out
        })
    }

    /// Whether the work must stop (cancelled, or past the deadline).
    pub fn cancelled(&self) -> bool {
        self.stopped().is_some()
    }

    /// The reason to stop, if any: a cancel wins over the time limit.
    pub fn stopped(&self) -> Option<Stop> {
        if self.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Some(Stop::Cancelled);
        }
        self.deadline
            .is_some_and(|d| Instant::now() >= d)
            .then_some(Stop::TimeLimit)
    }

    /// `Err` once the work must stop: called between the passes over the data, so a stop is
    /// seen within about one pass wherever the work is.
    pub fn checkpoint(&self) -> Result<(), Stop> {
        self.stopped().map_or(Ok(()), Err)
    }
}

/// Runs the chosen solver.
pub fn solve<P: LeastSquares + ?Sized>(
    kind: SolverKind,
    problem: &mut P,
    x0: &[f64],
    bounds: &Bounds,
    settings: &Settings,
    control: Control<'_>,
) -> Report {
    match kind {
        SolverKind::TrustRegion => tr::minimize(problem, x0, bounds, settings, control),
        SolverKind::LevenbergMarquardt => lm::minimize(problem, x0, bounds, settings, control),
    }
}

#[cfg(test)]
mod tests;
