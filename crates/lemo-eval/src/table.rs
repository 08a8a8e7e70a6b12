//! Metrics per method or stage as a markdown table.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::{EvalError, Result};

/// One row of a [`MetricsTable`]: a method or stage and its value per column (None = not computed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    pub name: String,
    pub values: Vec<Option<f64>>,
}

/// Metrics per method/stage, written as a markdown table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MetricsTable {
    /// Column headers, e.g. "PSKL-J (P,A)", with units where they have one ("MPJPE (mm)").
    pub columns: Vec<String>,
    pub rows: Vec<TableRow>,
}

impl MetricsTable {
    pub fn new(columns: &[&str]) -> Self {
        MetricsTable {
            columns: columns.iter().map(|c| c.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// Adds a row; it must have one value per column.
    pub fn push(&mut self, name: &str, values: Vec<Option<f64>>) -> Result<&mut Self> {
        if values.len() != self.columns.len() {
            return Err(EvalError::Invalid {
                what: format!("table row {name:?}"),
                message: format!(
                    "{} values, expected {} (one per column)",
                    values.len(),
                    self.columns.len()
                ),
            });
        }
        self.rows.push(TableRow {
            name: name.to_string(),
            values,
        });
        Ok(self)
    }

    /// The markdown table, values with `decimals` decimals, "–" where a value is missing.
    pub fn to_markdown(&self, decimals: usize) -> String {
        let esc = |s: &str| s.replace('|', "\\|");
        let mut out = String::new();
        let _ = write!(out, "| method |");
        for c in &self.columns {
            let _ = write!(out, " {} |", esc(c));
        }
        out.push('\n');
        out.push_str("|---|");
        for _ in &self.columns {
            out.push_str("---:|");
        }
        out.push('\n');
        for r in &self.rows {
            let _ = write!(out, "| {} |", esc(&r.name));
            for v in &r.values {
                match v {
                    Some(x) => {
                        let _ = write!(out, " {x:.decimals$} |");
                    }
                    None => out.push_str(" – |"),
                }
            }
            out.push('\n');
        }
        out
    }
}
