//! progress.csv, declared once: its columns, its rows, reading its curves back and cutting
//! it to a checkpoint's step on resume.

use crate::error::Error;
use crate::rl::trainer::EpisodeStats;
use crate::task::env::COMPONENTS;
use std::path::Path;

/// The evaluation sets of a run, in their column order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EvalSet {
    /// The shipped linear paths.
    Linear,
    /// The shipped slope paths.
    Slope,
    /// Random lines in the working region, never the shipped paths: model selection.
    Validation,
}

impl EvalSet {
    pub const ALL: [EvalSet; 3] = [EvalSet::Linear, EvalSet::Slope, EvalSet::Validation];

    /// Its progress.csv column: mean rmse over the set, cm.
    pub fn column(self) -> &'static str {
        match self {
            EvalSet::Linear => "eval_linear_rmse_cm",
            EvalSet::Slope => "eval_slope_rmse_cm",
            EvalSet::Validation => "eval_val_rmse_cm",
        }
    }

    /// Its name in a plot's legend.
    pub fn label(self) -> &'static str {
        match self {
            EvalSet::Linear => "linear paths",
            EvalSet::Slope => "slope paths",
            EvalSet::Validation => "validation paths",
        }
    }
}

/// Columns of progress.csv: the episode, the env's reward components, the losses, the
/// evaluations and the speed.
pub fn columns() -> Vec<&'static str> {
    let mut cols = vec!["step", "episode", "return"];
    cols.extend(COMPONENTS);
    cols.extend(["critic_loss", "actor_loss"]);
    cols.extend(EvalSet::ALL.map(EvalSet::column));
    cols.extend(["wall_s", "steps_per_s"]);
    cols
}

pub fn header() -> String {
    columns().join(",") + "\n"
}

/// One row (`columns`' order) at the end of an episode; `evals` on evaluation rows only.
pub struct Row<'a> {
    pub step: u64,
    pub ep: &'a EpisodeStats,
    /// The last update's critic and actor losses.
    pub losses: (f64, f64),
    pub evals: Option<[f64; 3]>,
    pub wall_s: f64,
    pub steps_per_s: f64,
}

impl Row<'_> {
    /// Its values in `columns`' order; none for the evaluations of a row without them.
    pub fn values(&self) -> Vec<Option<f64>> {
        let mut v = vec![Some(self.step as f64), Some(self.ep.episode as f64), Some(self.ep.ret)];
        v.extend(self.ep.components.iter().map(|&c| Some(c)));
        v.extend([Some(self.losses.0), Some(self.losses.1)]);
        v.extend(self.evals.map_or([None; 3], |e| e.map(Some)));
        v.extend([Some(self.wall_s), Some(self.steps_per_s)]);
        v
    }

    pub fn to_csv(&self) -> String {
        let field = |(c, v): (&str, Option<f64>)| v.map_or(String::new(), |v| format!("{v:.*}", decimals(c)));
        columns().into_iter().zip(self.values()).map(field).collect::<Vec<_>>().join(",")
    }
}

/// The decimals a column is written with.
fn decimals(column: &str) -> usize {
    match column {
        "step" | "episode" => 0,
        "return" => 3,
        "wall_s" => 2,
        "steps_per_s" => 1,
        c if c.starts_with("eval_") => 3,
        _ => 5,
    }
}

/// The step of a data row (none for a header or a damaged line).
fn row_step(line: &str) -> Option<u64> {
    line.split(',').next()?.parse().ok()
}

/// Keep the rows up to `step` (after a resume from a checkpoint taken at `step`), under
/// this version's header whatever the file's first line was.
pub fn truncate(path: &Path, step: u64) -> Result<(), Error> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut keep = header();
    for line in text.lines().filter(|l| row_step(l).is_some_and(|s| s <= step)) {
        keep += line;
        keep += "\n";
    }
    crate::files::write_atomic(path, keep.as_bytes()).map_err(|e| Error::io("write", path, e))
}

/// A run's progress.csv as read back: its header's columns and, per data row, its step and
/// each column's value (None: empty, not a number or missing).
pub struct Table {
    pub columns: Vec<String>,
    pub rows: Vec<(u64, Vec<Option<f64>>)>,
}

impl Table {
    /// The position of column `name`, if the header has it.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }
}

/// The progress.csv of the run in `dir`, the file read once; a file without its header has
/// none of the known columns, a damaged line is no row.
pub fn read(dir: &Path) -> Table {
    let text = std::fs::read_to_string(dir.join("progress.csv")).unwrap_or_default();
    let mut lines = text.lines();
    let columns: Vec<String> = lines.next().unwrap_or("").split(',').map(String::from).collect();
    let rows = lines
        .filter_map(|line| {
            let mut cells = line.split(',').map(|v| v.parse::<f64>().ok());
            let values = (0..columns.len()).map(|_| cells.next().flatten()).collect();
            Some((row_step(line)?, values))
        })
        .collect();
    Table { columns, rows }
}

/// The (step, value) points of each set's column in a run's progress.csv (its evaluation
/// rows).
pub fn eval_curves(dir: &Path, sets: &[EvalSet]) -> Vec<Vec<(f64, f64)>> {
    let table = read(dir);
    let cols: Vec<Option<usize>> = sets.iter().map(|s| table.column(s.column())).collect();
    let mut curves = vec![Vec::new(); sets.len()];
    for (step, values) in &table.rows {
        for (curve, col) in curves.iter_mut().zip(&cols) {
            if let Some(v) = col.and_then(|c| values[c]).filter(|v| v.is_finite()) {
                curve.push((*step as f64, v));
            }
        }
    }
    curves
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode() -> EpisodeStats {
        EpisodeStats { episode: 4, ret: -1.5, len: 10, components: vec![0.25; COMPONENTS.len()] }
    }

    /// A row has a field for every column, an evaluation row its figures under their names.
    #[test]
    fn rows_fit_the_header_and_curves_read_them_back() {
        let dir = std::env::temp_dir().join(format!("exc-progress-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ep = episode();
        let row = |step, evals| Row { step, ep: &ep, losses: (0.5, -2.0), evals, wall_s: 1.0, steps_per_s: 9.0 };
        let text = header() + &row(10, None).to_csv() + "\n" + &row(20, Some([1.0, 2.0, 3.0])).to_csv() + "\n";
        assert!(text.lines().all(|l| l.split(',').count() == columns().len()));
        std::fs::write(dir.join("progress.csv"), &text).unwrap();
        let curves = eval_curves(&dir, &[EvalSet::Slope, EvalSet::Validation]);
        assert_eq!(curves, vec![vec![(20.0, 2.0)], vec![(20.0, 3.0)]]);
        // resumed at step 15: the later row goes; a lost header comes back
        std::fs::write(dir.join("progress.csv"), text.lines().skip(1).collect::<Vec<_>>().join("\n")).unwrap();
        truncate(&dir.join("progress.csv"), 15).unwrap();
        let kept = std::fs::read_to_string(dir.join("progress.csv")).unwrap();
        assert_eq!(kept, header() + &row(10, None).to_csv() + "\n");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
