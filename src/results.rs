//! What the commands share about a compiled model and its values: the states that exist and
//! start, the planning model over behaviors, and the `values.csv` table.
//!
//! Input: the kernel IR, a compiled or interpreted kernel, values and a policy. Output: state
//! lists, an explicit planning model, text of values. Invariant: a value is written the same
//! way everywhere (full precision, `inf` and `-inf` for the infinities).

use crate::failure::Failure;
use hybridc_compiler::behavior::{self, Stepper};
use hybridc_compiler::lower::KernelIr;
use hybridc_compiler::model;
use hybridc_runtime::explicit::ExplicitModel;
use hybridc_runtime::{Model, NO_CHOICE};
use std::io::Write;
use std::path::Path;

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
) -> Result<Option<ExplicitModel>, Failure> {
    if ir.behaviors.is_empty() {
        return Ok(None);
    }
    behavior::planning_model(kernel, ir, max_steps)
        .map(Some)
        .map_err(|e| Failure::Model(e.to_string()))
}

/// A value as `values.csv` writes it: full precision, `inf` and `-inf` for infinities.
pub fn fmt_value(v: f64) -> String {
    if v == f64::INFINITY {
        "inf".into()
    } else if v == f64::NEG_INFINITY {
        "-inf".into()
    } else {
        format!("{v}")
    }
}

/// A value as `summary.json` writes it: a number, the text of an infinity (`"inf"`,
/// `"-inf"`), or `null` for NaN (no value).
pub fn json_number(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else if v.is_nan() {
        serde_json::Value::Null
    } else {
        serde_json::json!(fmt_value(v))
    }
}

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
        for &s in self.existing {
            self.write_row(&mut w, s)?;
        }
        w.flush()
    }

    fn write_row(&self, w: &mut impl Write, s: usize) -> std::io::Result<()> {
        let layout = &self.ir.layout;
        let (mode, vars) = layout.decode(s as u64);
        let vars: Vec<String> = vars
            .iter()
            .zip(&layout.axes)
            .map(|(v, a)| a.show(*v))
            .collect();
        let action = if self.policy[s] == NO_CHOICE {
            String::new()
        } else {
            self.names_from.choice_name(self.policy[s])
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
