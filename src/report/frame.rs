//! Result tables in memory, a typed vector per column, for a program that
//! embeds the library (the Python package's DataFrames): the same columns
//! and types as the Parquet file (`report::columns`), with text as
//! categories (codes and their names: a million rows hold a few model and
//! status names, not a million strings) and absent values as a mask.
//!
//! A plain grid's or sweep's rows become columns straight from the rows
//! (`Frame::push`), block by block while the run goes; the branches'
//! tables are built cell by cell (`Frame::typed`, `push_row`) and their
//! CSV written from the frame (`Frame::csv`); the other tables (census,
//! jumps, traces, comparisons) are read back from the CSV the command
//! renders (`Frame::from_csv`), so they hold exactly what the CSV says,
//! each column typed as its Layout kind or, for the columns a Layout does
//! not know, as its name says (`INTEGER_COLUMNS`) or its values read.

use super::columns::{Cell, Kind, cell};
use super::csv_out::Layout;
use crate::engine::Row;
use crate::schedule::Lane;
use anyhow::{Context, Result};
use std::collections::HashMap;

/// One column's values.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    F64(Vec<f64>),
    F32(Vec<f32>),
    /// `valid[i]` false: row i has no value
    I32 {
        values: Vec<i32>,
        valid: Vec<bool>,
    },
    I64 {
        values: Vec<i64>,
        valid: Vec<bool>,
    },
    /// code -1: no value
    Text {
        codes: Vec<i32>,
        categories: Vec<String>,
        index: HashMap<String, i32>,
    },
}

impl Values {
    fn text() -> Self {
        Values::Text {
            codes: vec![],
            categories: vec![],
            index: HashMap::new(),
        }
    }

    pub fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::F32(v) => v.len(),
            Values::I32 { values, .. } => values.len(),
            Values::I64 { values, .. } => values.len(),
            Values::Text { codes, .. } => codes.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn push_text(&mut self, t: Option<&str>) {
        if let Values::Text {
            codes,
            categories,
            index,
        } = self
        {
            let code = match t {
                None => -1,
                Some(t) => match index.get(t) {
                    Some(&c) => c,
                    None => {
                        let c = categories.len() as i32;
                        categories.push(t.to_string());
                        index.insert(t.to_string(), c);
                        c
                    }
                },
            };
            codes.push(code);
        }
    }

    fn push_cell(&mut self, c: Cell) {
        match (self, c) {
            (v @ Values::Text { .. }, Cell::Text(t)) => v.push_text(Some(t)),
            (v @ Values::Text { .. }, Cell::Owned(t)) => v.push_text(Some(&t)),
            (v @ Values::Text { .. }, _) => v.push_text(None),
            (Values::F64(v), Cell::Param(x) | Cell::Real(x)) => v.push(x),
            (Values::F64(v), _) => v.push(f64::NAN),
            (Values::F32(v), Cell::Param(x) | Cell::Real(x)) => v.push(x as f32),
            (Values::F32(v), _) => v.push(f32::NAN),
            (Values::I32 { values, valid }, Cell::Int(n)) => {
                values.push(n as i32);
                valid.push(true);
            }
            (Values::I32 { values, valid }, _) => {
                values.push(0);
                valid.push(false);
            }
            (Values::I64 { values, valid }, Cell::Int(n)) => {
                values.push(n as i64);
                valid.push(true);
            }
            (Values::I64 { values, valid }, _) => {
                values.push(0);
                valid.push(false);
            }
        }
    }

    /// A CSV field into a column of this type; an empty field is no value.
    fn push_field(&mut self, f: &str) -> Result<()> {
        let real = |f: &str| -> Result<f64> {
            if f.is_empty() {
                Ok(f64::NAN)
            } else {
                f.parse::<f64>()
                    .with_context(|| format!("{f:?} is not a number"))
            }
        };
        match self {
            v @ Values::Text { .. } => v.push_text((!f.is_empty()).then_some(f)),
            Values::F64(v) => v.push(real(f)?),
            // parsed as f32 directly: the shortest f32 text reads back to
            // the very value the run computed
            Values::F32(v) => v.push(if f.is_empty() {
                f32::NAN
            } else {
                f.parse::<f32>()
                    .with_context(|| format!("{f:?} is not a number"))?
            }),
            Values::I32 { values, valid } => {
                values.push(if f.is_empty() { 0 } else { f.parse()? });
                valid.push(!f.is_empty());
            }
            Values::I64 { values, valid } => {
                values.push(if f.is_empty() { 0 } else { f.parse()? });
                valid.push(!f.is_empty());
            }
        }
        Ok(())
    }
}

/// The empty column of a Layout kind.
fn of_kind(k: Kind, f32: bool) -> Values {
    match k {
        Kind::Text | Kind::OptText => Values::text(),
        Kind::Param => Values::F64(vec![]),
        Kind::Real if f32 => Values::F32(vec![]),
        Kind::Real => Values::F64(vec![]),
        Kind::OptInt32 => Values::I32 {
            values: vec![],
            valid: vec![],
        },
        Kind::OptInt64 => Values::I64 {
            values: vec![],
            valid: vec![],
        },
    }
}

/// Columns outside a Layout that hold counts or indices (the census's, the
/// sections', the traces' and the jumps'): integers, not the floats their
/// values would read as.
pub const INTEGER_COLUMNS: [&str; 11] = [
    "attractor",
    "attractors",
    "starts",
    "start",
    "cycle",
    "pairs",
    "speed_points",
    "primary_overlap_points",
    "second_overlap_points",
    "up_lane",
    "down_lane",
];

/// A column's type in a table built cell by cell (`Frame::typed`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColumnKind {
    /// f64, NaN where absent
    Real,
    /// i64 with a mask
    Int,
    /// categories
    Text,
}

/// A table: named columns of equal length.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    pub columns: Vec<(String, Values)>,
}

impl Frame {
    /// The empty table of a Layout's columns.
    pub fn for_layout(l: &Layout) -> Self {
        Frame {
            columns: l
                .columns
                .iter()
                .map(|c| (c.name.clone(), of_kind(c.kind, l.f32)))
                .collect(),
        }
    }

    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.1.len())
    }

    pub fn column(&self, name: &str) -> Option<&Values> {
        self.columns.iter().find(|c| c.0 == name).map(|c| &c.1)
    }

    /// Every row of `items` (lane index, its rows), in order: what
    /// `csv_out::lines` writes of them, as values.
    pub fn push(&mut self, lanes: &[Lane], items: &[(usize, &[Row])], l: &Layout) {
        for (c, (_, values)) in l.columns.iter().zip(self.columns.iter_mut()) {
            for (i, rows) in items {
                for (k, row) in rows.iter().enumerate() {
                    values.push_cell(cell(c.source, &lanes[*i], k, row));
                }
            }
        }
    }

    /// An empty table of these columns, filled row by row (`push_row`) and
    /// written as CSV from its own values (`csv`): what a program gets and
    /// what the file says are the same cells.
    pub fn typed(columns: &[(&str, ColumnKind)]) -> Self {
        Frame {
            columns: columns
                .iter()
                .map(|&(name, k)| {
                    let v = match k {
                        ColumnKind::Real => Values::F64(vec![]),
                        ColumnKind::Int => Values::I64 {
                            values: vec![],
                            valid: vec![],
                        },
                        ColumnKind::Text => Values::text(),
                    };
                    (name.to_string(), v)
                })
                .collect(),
        }
    }

    /// One row, a cell per column in order.
    pub fn push_row(&mut self, cells: Vec<Cell>) {
        assert_eq!(cells.len(), self.columns.len(), "a cell per column");
        for ((_, v), c) in self.columns.iter_mut().zip(cells) {
            v.push_cell(c);
        }
    }

    /// The table as CSV: its header, then every row's values as the
    /// library writes numbers (`csv_out::num`: the shortest text that
    /// reads back to the value, `NaN` for none), an absent integer or text
    /// as an empty field.
    pub fn csv(&self) -> String {
        let mut w = csv::WriterBuilder::new().from_writer(vec![]);
        w.write_record(self.columns.iter().map(|c| c.0.as_str()))
            .expect("to memory");
        let mut rec: Vec<String> = Vec::with_capacity(self.columns.len());
        for i in 0..self.rows() {
            rec.clear();
            for (_, v) in &self.columns {
                rec.push(match v {
                    Values::F64(x) => super::csv_out::num(x[i], false),
                    Values::F32(x) => super::csv_out::num(x[i] as f64, true),
                    Values::I32 { values, valid } => {
                        if valid[i] {
                            values[i].to_string()
                        } else {
                            String::new()
                        }
                    }
                    Values::I64 { values, valid } => {
                        if valid[i] {
                            values[i].to_string()
                        } else {
                            String::new()
                        }
                    }
                    Values::Text {
                        codes, categories, ..
                    } => match codes[i] {
                        c if c < 0 => String::new(),
                        c => categories[c as usize].clone(),
                    },
                });
            }
            w.write_record(&rec).expect("to memory");
        }
        String::from_utf8(w.into_inner().expect("to memory")).expect("UTF-8")
    }

    /// A CSV the library rendered: each column typed by `kind` (a Layout's
    /// columns), else an integer where `INTEGER_COLUMNS` names it, a float
    /// where every field reads as one (f32 where `f32` says so), text
    /// otherwise.
    pub fn from_csv(bytes: &[u8], kind: &dyn Fn(&str) -> Option<Kind>, f32: bool) -> Result<Self> {
        let mut r = csv::Reader::from_reader(bytes);
        let names: Vec<String> = r.headers()?.iter().map(str::to_string).collect();
        let records: Vec<csv::StringRecord> = r.records().collect::<Result<_, _>>()?;
        let mut columns = Vec::with_capacity(names.len());
        for (j, name) in names.iter().enumerate() {
            let fields = || records.iter().map(move |rec| rec.get(j).unwrap_or(""));
            let numeric = || {
                fields().all(|f| f.is_empty() || f.parse::<f64>().is_ok())
                    && fields().any(|f| !f.is_empty())
            };
            let mut values = match kind(name) {
                Some(k) => of_kind(k, f32),
                None if INTEGER_COLUMNS.contains(&name.as_str()) => Values::I64 {
                    values: vec![],
                    valid: vec![],
                },
                None if numeric() => Values::F64(vec![]),
                None => Values::text(),
            };
            for f in fields() {
                values
                    .push_field(f)
                    .with_context(|| format!("column {name}"))?;
            }
            columns.push((name.clone(), values));
        }
        Ok(Frame { columns })
    }

    /// A CSV whose columns a Layout types where it has them.
    pub fn from_layout_csv(bytes: &[u8], l: &Layout) -> Result<Self> {
        Frame::from_csv(
            bytes,
            &|name| l.columns.iter().find(|c| c.name == name).map(|c| c.kind),
            l.f32,
        )
    }

    /// A CSV with no Layout behind it (a trace, the jumps), f64 throughout.
    pub fn from_plain_csv(bytes: &[u8]) -> Result<Self> {
        Frame::from_csv(bytes, &|_| None, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table built cell by cell writes the CSV its cells say (the
    /// shortest f64 text, `NaN`, empty fields for absent values, quoted
    /// text), and that CSV read back with the same types is the same frame.
    #[test]
    fn a_typed_frame_is_the_csv_it_writes() {
        let mut f = Frame::typed(&[
            ("model", ColumnKind::Text),
            ("speed_rpm", ColumnKind::Real),
            ("parent", ColumnKind::Int),
            ("detail", ColumnKind::Text),
        ]);
        f.push_row(vec![
            Cell::Text("MWF"),
            Cell::Real(1623.4891),
            Cell::Empty,
            Cell::Owned("a, b".into()),
        ]);
        f.push_row(vec![
            Cell::Text("MWF"),
            Cell::Real(f64::NAN),
            Cell::Int(3),
            Cell::Empty,
        ]);
        let text = f.csv();
        assert_eq!(
            text,
            "model,speed_rpm,parent,detail\nMWF,1.6234891e3,,\"a, b\"\nMWF,NaN,3,\n"
        );
        let kinds = |name: &str| match name {
            "model" | "detail" => Some(Kind::Text),
            "speed_rpm" => Some(Kind::Param),
            _ => Some(Kind::OptInt64),
        };
        let back = Frame::from_csv(text.as_bytes(), &kinds, false).unwrap();
        assert_eq!(back.csv(), text);
        assert_eq!(back.rows(), 2);
        assert!(
            matches!(back.column("parent"), Some(Values::I64 { valid, .. }) if valid == &[false, true])
        );
    }
}
