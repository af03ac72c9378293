//! What the commands share about a compiled model and its values: building it for a choice
//! set ([`Built`]: lowered, compiled, and the planning model over its behaviors, the sequence
//! `simulate`, `shoot`, `learn` and the views run before they solve), the states that exist
//! and start, the planning model over behaviors, the `values.csv` table and `trajectory.csv`.
//!
//! Input: the kernel IR, a compiled or interpreted kernel, values and a policy. Output: state
//! lists, an explicit planning model, text of values. Invariant: a value is written the same
//! way everywhere, through [`fmt_value`] and [`json_number`] in the process's one
//! [`Precision`] (set once by the command line's `--precision`, before any output: 12
//! significant digits, or the exact shortest round trip), `inf` and `-inf` for the infinities
//! in text and `null` in JSON; a grid coordinate as its grid's decimal
//! ([`hybridc_ir::num::grid_point`]).

use crate::cli::Session;
use crate::failure::Failure;
use crate::progress::Reporter;
use hybridc_compiler::behavior::PlanningModel;
use hybridc_compiler::behavior::{self, Stepper};
use hybridc_compiler::lower::KernelIr;
use hybridc_compiler::model;
use hybridc_compiler::simulate::Row;
pub use hybridc_ir::num::Precision;
use hybridc_jit::CompiledKernel;
use hybridc_runtime::{Model, NO_CHOICE};
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

/// Whether values are written in [`Precision::Full`] (set by `--precision full`).
static FULL_PRECISION: AtomicBool = AtomicBool::new(false);

/// Sets the precision every value of this process is written in.
pub fn set_precision(p: Precision) {
    FULL_PRECISION.store(p == Precision::Full, Ordering::Relaxed);
}

/// The precision values are written in.
pub fn precision() -> Precision {
    if FULL_PRECISION.load(Ordering::Relaxed) {
        Precision::Full
    } else {
        Precision::Readable
    }
}

/// The states that exist (not forbidden, inside their mode's invariant).
pub fn existing_states(ir: &KernelIr) -> Vec<usize> {
    hybridc_ir::interp::existing_states(ir)
}

/// The existing states where a start declaration holds (all of them when there is none).
pub fn start_states(ir: &KernelIr, existing: &[usize]) -> Vec<usize> {
    hybridc_ir::interp::start_states(ir, existing)
}

/// With behaviors, the semi-MDP the planner works on, whose behavior choices are computed here
/// by the kernel's successor function (exact macro models); without, `None`: the planner works
/// on the kernel itself.
pub fn planning_model(
    kernel: &dyn Stepper,
    ir: &KernelIr,
    max_steps: u64,
) -> Result<Option<PlanningModel>, Failure> {
    if ir.behaviors.is_empty() {
        return Ok(None);
    }
    behavior::planning_model(kernel, ir, max_steps)
        .map(Some)
        .map_err(|e| Failure::Model(e.to_string()))
}

/// A model lowered for one choice set and compiled, with the planning model over its
/// behaviors (`None` without behaviors: the planner solves the kernel itself).
pub struct Built {
    /// The kernel IR.
    pub ir: KernelIr,
    /// The compiled kernel.
    pub kernel: CompiledKernel,
    /// The planning model over behaviors ([`planning_model`]).
    pub planning: Option<PlanningModel>,
}

impl Built {
    /// Lowers `model` for `use_`, lets `fits` refuse the IR before anything is compiled (a view
    /// that cannot show it), compiles it and builds the planning model, each a stage that
    /// `reporter` reports.
    pub fn new(
        session: &mut Session,
        model: &model::Model,
        use_: model::Use,
        reporter: &Reporter,
        fits: &dyn Fn(&KernelIr) -> Result<(), Failure>,
    ) -> Result<Built, Failure> {
        let ir = reporter.stage("lowering", || session.lower(model, use_))?;
        fits(&ir)?;
        let kernel = reporter.stage("compilation", || session.compile(ir.clone()))?;
        let planning =
            reporter.stage_when(!ir.behaviors.is_empty(), "behavior macro models", || {
                planning_model(&kernel, &ir, model.solve.max_steps)
            })?;
        Ok(Built {
            ir,
            kernel,
            planning,
        })
    }

    /// What the planner solves: the planning model over behaviors, or the kernel.
    pub fn planner(&self) -> &dyn Model {
        match &self.planning {
            Some(m) => m,
            None => &self.kernel,
        }
    }
}

/// A value as text (`values.csv`, the summaries) in the process's precision: `652.661`,
/// `inf` and `-inf` for infinities, `NaN`.
pub fn fmt_value(v: f64) -> String {
    precision().show(v)
}

/// A value as `summary.json` writes it: a JSON number in the process's precision, or `null`
/// for an infinity or a NaN (JSON has neither; the fields beside it say why).
pub fn json_number(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(precision().round(v))
    } else {
        serde_json::Value::Null
    }
}

/// A duration in seconds as `summary.json` writes it: rounded to the microsecond (a
/// measurement, with no more digits than the clock justifies).
pub fn json_seconds(s: f64) -> serde_json::Value {
    json_number((s * 1e6).round() / 1e6)
}

/// Most values of an axis whose texts `values.csv` computes once.
const MAX_LISTED_COORDINATES: u64 = 1 << 20;

/// The rows of `values.csv`: `mode,<state vars>,value,action` (plus `lower,upper` when there
/// are bounds), one per existing state.
pub struct ValueTable<'a> {
    /// The checked model (its state variables name the columns).
    pub model: &'a model::Model,
    /// The layout that decodes state indices.
    pub ir: &'a KernelIr,
    /// The model whose choices the policy indexes (it names them).
    pub names_from: &'a dyn Model,
    /// One value per state.
    pub values: &'a [f64],
    /// One choice per state (`NO_CHOICE` for none).
    pub policy: &'a [u32],
    /// The states to write, in order.
    pub existing: &'a [usize],
    /// Lower and upper bounds per state (interval iteration).
    pub bounds: Option<(&'a [f64], &'a [f64])>,
}

impl ValueTable<'_> {
    /// Writes the table to `path`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let file = std::fs::File::create(path)?;
        let mut w = std::io::BufWriter::new(file);
        let names: Vec<&str> = self.model.states.iter().map(|s| s.name.as_str()).collect();
        write!(w, "mode,{},value,action", names.join(","))?;
        if self.bounds.is_some() {
            write!(w, ",lower,upper")?;
        }
        writeln!(w)?;
        let coords = self.coordinates();
        for &s in self.existing {
            self.write_row(&mut w, s, &coords)?;
        }
        w.flush()
    }

    /// The text of every coordinate of each axis, computed once (an axis has far fewer
    /// values than the table has rows); `None` for an axis too long to list.
    fn coordinates(&self) -> Vec<Option<Vec<String>>> {
        self.ir
            .layout
            .axes
            .iter()
            .map(|a| {
                (a.count <= MAX_LISTED_COORDINATES)
                    .then(|| (0..a.count as i64).map(|i| a.show(a.lo + i)).collect())
            })
            .collect()
    }

    fn write_row(
        &self,
        w: &mut impl Write,
        s: usize,
        coords: &[Option<Vec<String>>],
    ) -> std::io::Result<()> {
        let layout = &self.ir.layout;
        let (mode, vars) = layout.decode(s as u64);
        let vars: Vec<String> = vars
            .iter()
            .zip(&layout.axes)
            .zip(coords)
            .map(|((v, a), listed)| {
                listed
                    .as_ref()
                    .and_then(|texts| texts.get((*v - a.lo) as usize))
                    .cloned()
                    .unwrap_or_else(|| a.show(*v))
            })
            .collect();
        let action = if self.policy[s] == NO_CHOICE {
            String::new()
        } else {
            csv_field(&self.names_from.choice_name(self.policy[s]))
        };
        write!(
            w,
            "{},{},{},{}",
            layout.modes[mode],
            vars.join(","),
            fmt_value(self.values[s]),
            action
        )?;
        if let Some((lo, hi)) = self.bounds {
            write!(w, ",{},{}", fmt_value(lo[s]), fmt_value(hi[s]))?;
        }
        writeln!(w)
    }
}

/// A CSV field: as it is, or quoted (its quotes doubled) where it holds a comma, a quote or a
/// line break, as a flow choice's name over two controls does (`u=1,w=-1`).
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// Writes `trajectory.csv` (`t,mode,<state>,<controls>,event,cost`) into `dir` (`simulate` and
/// `shoot`).
pub fn write_trajectory(dir: &Path, model: &model::Model, rows: &[Row]) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let mut w = std::io::BufWriter::new(std::fs::File::create(dir.join("trajectory.csv"))?);
    let states: Vec<&str> = model.states.iter().map(|s| s.name.as_str()).collect();
    let controls: Vec<&str> = model.controls.iter().map(|c| c.name.as_str()).collect();
    let mut header = vec!["t", "mode"];
    header.extend(&states);
    header.extend(&controls);
    header.extend(["event", "cost"]);
    writeln!(w, "{}", header.join(","))?;
    for r in rows {
        // Off-grid points of the continuous trajectory: values to the process's precision.
        let mut cells = vec![fmt_value(r.t), model.modes[r.mode].name.clone()];
        cells.extend(r.x.iter().map(|&v| fmt_value(v)));
        cells.extend(r.u.iter().map(|&v| fmt_value(v)));
        cells.push(csv_field(&r.event));
        cells.push(fmt_value(r.cost));
        writeln!(w, "{}", cells.join(","))?;
    }
    w.flush()
}
