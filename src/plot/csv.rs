//! Reading the CSV files that `simulate --out` and `learn --out` write, for plotting:
//! `trajectory.csv` (`t,mode,<state>,<controls>,event,cost`) and `curve.csv`
//! (`episode,rms_error,max_error,return,steps`).
//!
//! Input: a file's text and what the plot needs of it. Output: the columns as numbers, or a
//! message naming the file, the line and the column that is wrong (the caller makes it a usage
//! error). Invariant: columns are found by their header names, so extra columns (controls) and
//! any column order are accepted; `inf`, `-inf` and `NaN` read as themselves.

use std::path::Path;

/// One row of a trajectory: its time, its mode's index and the state variables' values.
#[derive(Clone, Debug)]
pub struct TrajectoryRow {
    /// The time.
    pub t: f64,
    /// The mode's index.
    pub mode: usize,
    /// The value of each state variable, in declaration order.
    pub x: Vec<f64>,
}

/// The cells of each data line, with its line number.
type Rows<'a> = Vec<(usize, Vec<&'a str>)>;

/// The header's columns and the data lines (with their line numbers) of a CSV text.
fn table<'a>(path: &Path, text: &'a str) -> Result<(Vec<&'a str>, Rows<'a>), String> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(format!("{} is empty", path.display()));
    };
    let header: Vec<&str> = cells(header);
    let rows = lines.map(|(n, l)| (n + 1, cells(l))).collect();
    Ok((header, rows))
}

/// The cells of one CSV line, split at the commas outside quotes (a quoted cell, such as a
/// choice name over two controls `"u=1,w=-1"`, keeps its quotes: only numbers are read).
fn cells(line: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let (mut start, mut quoted) = (0, false);
    for (i, c) in line.char_indices() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => {
                out.push(line[start..i].trim());
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(line[start..].trim());
    out
}

fn column(path: &Path, header: &[&str], name: &str) -> Result<usize, String> {
    header.iter().position(|h| *h == name).ok_or_else(|| {
        format!(
            "{} has no column `{name}` (its columns are {})",
            path.display(),
            header.join(", ")
        )
    })
}

fn number(path: &Path, line: usize, row: &[&str], k: usize, name: &str) -> Result<f64, String> {
    let cell = row.get(k).copied().unwrap_or("");
    cell.parse::<f64>().map_err(|_| {
        format!(
            "{} line {line}: `{cell}` in column `{name}` is not a number",
            path.display()
        )
    })
}

fn read(path: &Path) -> Result<String, String> {
    std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))
}

/// Reads a trajectory of a model with these state variables and modes.
pub fn trajectory(
    path: &Path,
    states: &[String],
    modes: &[String],
) -> Result<Vec<TrajectoryRow>, String> {
    let text = read(path)?;
    let (header, rows) = table(path, &text)?;
    let t = column(path, &header, "t")?;
    let mode = column(path, &header, "mode")?;
    let vars = states
        .iter()
        .map(|s| column(path, &header, s))
        .collect::<Result<Vec<_>, _>>()?;
    rows.iter()
        .map(|(line, row)| {
            let name = row.get(mode).copied().unwrap_or("");
            let m = modes.iter().position(|m| m == name).ok_or_else(|| {
                format!(
                    "{} line {line}: `{name}` is not a mode of the model (its modes are {})",
                    path.display(),
                    modes.join(", ")
                )
            })?;
            let x = vars
                .iter()
                .zip(states)
                .map(|(k, s)| number(path, *line, row, *k, s))
                .collect::<Result<Vec<_>, _>>()?;
            Ok(TrajectoryRow {
                t: number(path, *line, row, t, "t")?,
                mode: m,
                x,
            })
        })
        .collect()
}

/// Reads a learning curve: `(episode, rms_error)` per row.
pub fn curve(path: &Path) -> Result<Vec<(f64, f64)>, String> {
    let text = read(path)?;
    let (header, rows) = table(path, &text)?;
    let episode = column(path, &header, "episode")?;
    let rms = column(path, &header, "rms_error")?;
    rows.iter()
        .map(|(line, row)| {
            Ok((
                number(path, *line, row, episode, "episode")?,
                number(path, *line, row, rms, "rms_error")?,
            ))
        })
        .collect()
}
