//! Result tables in memory, a typed vector per column, for a program that
//! embeds the library (the Python package's DataFrames): the same columns
//! and types as the Parquet file (`report::columns`), with text as
//! categories (codes and their names: a million rows hold a few model and
//! status names, not a million strings) and absent values as a mask.
//!
//! Every table is built as columns from its cells, never read back from
//! text: a plain grid's or sweep's rows straight from the rows
//! (`Frame::push`), block by block while the run goes; the other tables
//! (census, jumps, traces, orbits, comparisons, branches) cell by cell
//! (`Frame::typed`, `push_row`), each column's kind saying how its CSV
//! writes it, and their CSV written from the frame (`Frame::csv`), so what
//! a program gets and what the file says are the same cells.

use super::columns::{Cell, Kind, cell};
use super::csv_out::Layout;
use crate::engine::Row;
use crate::schedule::Lane;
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
}

/// A column's type and how its CSV writes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColumnKind {
    /// f64, the shortest text that reads back to it (`csv_out::num`, `NaN`
    /// for none)
    Real,
    /// a real computed in f32: f32, its shortest f32 text
    Real32,
    /// f64 as `{}` writes it: a parameter as the config gives it (0.05,
    /// 1500)
    Plain,
    /// f64 as `{:e}` writes it
    Exp,
    /// f64 with this many decimals (`{:.N}`), held as the value that text
    /// reads as
    Fixed(usize),
    /// i32 with a mask
    Int32,
    /// i64 with a mask
    Int,
    /// categories
    Text,
}

impl ColumnKind {
    /// The kind of a Layout column (`report::columns`), its reals computed
    /// in f32 where `f32` says so.
    pub fn of(k: Kind, f32: bool) -> Self {
        match k {
            Kind::Text | Kind::OptText => ColumnKind::Text,
            Kind::Param => ColumnKind::Plain,
            Kind::Real if f32 => ColumnKind::Real32,
            Kind::Real => ColumnKind::Real,
            Kind::OptInt32 => ColumnKind::Int32,
            Kind::OptInt64 => ColumnKind::Int,
        }
    }

    /// The empty column of this kind.
    fn values(self) -> Values {
        match self {
            ColumnKind::Real | ColumnKind::Plain | ColumnKind::Exp | ColumnKind::Fixed(_) => {
                Values::F64(vec![])
            }
            ColumnKind::Real32 => Values::F32(vec![]),
            ColumnKind::Int32 => Values::I32 {
                values: vec![],
                valid: vec![],
            },
            ColumnKind::Int => Values::I64 {
                values: vec![],
                valid: vec![],
            },
            ColumnKind::Text => Values::text(),
        }
    }

    /// A real of this kind as its CSV field.
    fn real(self, x: f64) -> String {
        match self {
            ColumnKind::Plain => format!("{x}"),
            ColumnKind::Exp => format!("{x:e}"),
            ColumnKind::Fixed(n) => format!("{x:.n$}"),
            ColumnKind::Real32 => super::csv_out::num(x, true),
            _ => super::csv_out::num(x, false),
        }
    }
}

/// One column: its values, its kind, and the rows whose real is absent
/// (`Cell::Empty`: NaN among the values, an empty CSV field), in order.
#[derive(Clone, Debug, PartialEq)]
struct Written {
    kind: ColumnKind,
    absent: Vec<usize>,
}

/// A table: named columns of equal length.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    pub columns: Vec<(String, Values)>,
    /// how each column is written (`csv`)
    written: Vec<Written>,
}

impl Frame {
    /// The empty table of a Layout's columns.
    pub fn for_layout(l: &Layout) -> Self {
        let kinds: Vec<(&str, ColumnKind)> = l
            .columns
            .iter()
            .map(|c| (c.name.as_str(), ColumnKind::of(c.kind, l.f32)))
            .collect();
        Frame::typed(&kinds)
    }

    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.1.len())
    }

    pub fn column(&self, name: &str) -> Option<&Values> {
        self.columns.iter().find(|c| c.0 == name).map(|c| &c.1)
    }

    /// The kind of column `name`.
    pub fn kind(&self, name: &str) -> Option<ColumnKind> {
        let j = self.columns.iter().position(|c| c.0 == name)?;
        Some(self.written[j].kind)
    }

    /// Every row of `items` (lane index, its rows), in order: what
    /// `csv_out::lines` writes of them, as values.
    pub fn push(&mut self, lanes: &[Lane], items: &[(usize, &[Row])], l: &Layout) {
        for (c, (values, w)) in l.columns.iter().zip(
            self.columns
                .iter_mut()
                .map(|c| &mut c.1)
                .zip(&mut self.written),
        ) {
            for (i, rows) in items {
                for (k, row) in rows.iter().enumerate() {
                    w.put(values, cell(c.source, &lanes[*i], k, row));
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
                .map(|&(name, k)| (name.to_string(), k.values()))
                .collect(),
            written: columns
                .iter()
                .map(|&(_, kind)| Written {
                    kind,
                    absent: vec![],
                })
                .collect(),
        }
    }

    /// One row, a cell per column in order.
    pub fn push_row(&mut self, cells: Vec<Cell>) {
        assert_eq!(cells.len(), self.columns.len(), "a cell per column");
        for (((_, v), w), c) in self.columns.iter_mut().zip(&mut self.written).zip(cells) {
            w.put(v, c);
        }
    }

    /// The table as CSV: its header, then every row's values as its
    /// columns' kinds write them, an absent value as an empty field.
    pub fn csv(&self) -> String {
        let mut w = csv::WriterBuilder::new().from_writer(vec![]);
        w.write_record(self.columns.iter().map(|c| c.0.as_str()))
            .expect("to memory");
        let mut rec: Vec<String> = Vec::with_capacity(self.columns.len());
        // per column, the next of its absent rows
        let mut next = vec![0usize; self.columns.len()];
        for i in 0..self.rows() {
            rec.clear();
            for (((_, v), wr), at) in self.columns.iter().zip(&self.written).zip(&mut next) {
                let absent = wr.absent.get(*at) == Some(&i);
                if absent {
                    *at += 1;
                }
                rec.push(match v {
                    _ if absent => String::new(),
                    Values::F64(x) => wr.kind.real(x[i]),
                    Values::F32(x) => wr.kind.real(x[i] as f64),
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
}

impl Written {
    /// `c` appended to `v`, a column of this kind.
    fn put(&mut self, v: &mut Values, c: Cell) {
        let c = match (self.kind, c) {
            (ColumnKind::Fixed(n), Cell::Real(x) | Cell::Param(x)) if x.is_finite() => {
                Cell::Real(format!("{x:.n$}").parse().expect("a number"))
            }
            (_, Cell::Empty) if matches!(v, Values::F64(_) | Values::F32(_)) => {
                self.absent.push(v.len());
                Cell::Empty
            }
            (_, c) => c,
        };
        v.push_cell(c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table built cell by cell writes the CSV its cells say, each column
    /// as its kind writes it (the shortest f64 text and `NaN`, a parameter
    /// as `{}`, `{:e}`, fixed decimals), empty fields for absent values,
    /// quoted text; a fixed column holds the value its text reads as.
    #[test]
    fn a_typed_frame_is_the_csv_it_writes() {
        let mut f = Frame::typed(&[
            ("model", ColumnKind::Text),
            ("speed_rpm", ColumnKind::Real),
            ("parent", ColumnKind::Int),
            ("detail", ColumnKind::Text),
            ("viscosity", ColumnKind::Plain),
            ("dte0", ColumnKind::Exp),
            ("ratio", ColumnKind::Fixed(3)),
        ]);
        f.push_row(vec![
            Cell::Text("MWF"),
            Cell::Real(1623.4891),
            Cell::Empty,
            Cell::Owned("a, b".into()),
            Cell::Param(0.05),
            Cell::Real(1.5e-5),
            Cell::Real(1.10049),
        ]);
        f.push_row(vec![
            Cell::Text("MWF"),
            Cell::Real(f64::NAN),
            Cell::Int(3),
            Cell::Empty,
            Cell::Param(1500.0),
            Cell::Empty,
            Cell::Empty,
        ]);
        assert_eq!(
            f.csv(),
            "model,speed_rpm,parent,detail,viscosity,dte0,ratio\n\
             MWF,1.6234891e3,,\"a, b\",0.05,1.5e-5,1.100\n\
             MWF,NaN,3,,1500,,\n"
        );
        assert_eq!(f.rows(), 2);
        assert!(
            matches!(f.column("parent"), Some(Values::I64 { valid, .. }) if valid == &[false, true])
        );
        match f.column("ratio") {
            Some(Values::F64(v)) => assert!(v[0] == 1.1 && v[1].is_nan()),
            v => panic!("{v:?}"),
        }
        assert_eq!(f.kind("ratio"), Some(ColumnKind::Fixed(3)));
    }
}
