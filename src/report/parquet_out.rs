//! The rows of a plain grid as Apache Parquet (`--format parquet`), for
//! maps that pandas, polars or pyarrow users load: the CSV's columns with
//! types (names and model as text, parameters as doubles, metrics as
//! floats when computed in f32 and doubles in f64, `period` and
//! `diverged_sample` as integers, empty CSV fields as nulls), one row group
//! per finished block, Snappy-compressed, written through the `parquet`
//! crate's own column writers (no Arrow: the rows are already columns of
//! plain numbers).

use super::csv_out::{Layout, header};
use crate::config::param_spec;
use crate::engine::{Row, Status};
use crate::schedule::Lane;
use anyhow::{Context, Result};
use parquet::basic::Compression;
use parquet::column::writer::ColumnWriter;
use parquet::data_type::ByteArray;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use std::sync::Arc;

/// How a column is stored.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Text,
    OptText,
    Param,
    Real,
    OptInt32,
    OptInt64,
}

pub struct ParquetRows {
    writer: Option<SerializedFileWriter<std::fs::File>>,
    kinds: Vec<Kind>,
    f32: bool,
}

fn kinds(l: &Layout) -> Vec<(String, Kind)> {
    let h = header(l);
    let n_param = 3 + l.extra.len();
    h.into_iter()
        .enumerate()
        .map(|(i, name)| {
            let k = match name.as_str() {
                "model" | "status" => Kind::Text,
                "motion" => Kind::OptText,
                "period" => Kind::OptInt32,
                "diverged_sample" => Kind::OptInt64,
                _ if (1..=n_param).contains(&i) => Kind::Param,
                _ => Kind::Real,
            };
            (name, k)
        })
        .collect()
}

impl ParquetRows {
    pub fn create(file: std::fs::File, l: &Layout) -> Result<Self> {
        assert!(!l.sweep, "parquet output is for grid rows");
        let cols = kinds(l);
        let real = if l.f32 { "FLOAT" } else { "DOUBLE" };
        let fields: Vec<String> = cols
            .iter()
            .map(|(name, k)| {
                // column names as the CSV's; `amp_0.5` is a legal name
                match k {
                    Kind::Text => format!("REQUIRED BYTE_ARRAY {name} (UTF8);"),
                    Kind::OptText => format!("OPTIONAL BYTE_ARRAY {name} (UTF8);"),
                    Kind::Param => format!("REQUIRED DOUBLE {name};"),
                    Kind::Real => format!("REQUIRED {real} {name};"),
                    Kind::OptInt32 => format!("OPTIONAL INT32 {name};"),
                    Kind::OptInt64 => format!("OPTIONAL INT64 {name};"),
                }
            })
            .collect();
        let schema = parquet::schema::parser::parse_message_type(&format!(
            "message rows {{ {} }}",
            fields.join(" ")
        ))
        .context("the Parquet schema of the rows")?;
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .build();
        let writer = SerializedFileWriter::new(file, Arc::new(schema), Arc::new(props))?;
        Ok(ParquetRows {
            writer: Some(writer),
            kinds: cols.into_iter().map(|c| c.1).collect(),
            f32: l.f32,
        })
    }

    /// One row group: every row of `items` (lane, its rows).
    pub fn write(&mut self, lanes: &[Lane], items: &[(usize, &[Row])], l: &Layout) -> Result<()> {
        let rows: Vec<(&Lane, usize, &Row)> = items
            .iter()
            .flat_map(|(i, rs)| rs.iter().enumerate().map(move |(k, r)| (&lanes[*i], k, r)))
            .collect();
        if rows.is_empty() {
            return Ok(());
        }
        let w = self.writer.as_mut().expect("open until finished");
        let mut rg = w.next_row_group()?;
        let mut c = 0usize;
        let n_param = 3 + l.extra.len();
        while let Some(mut col) = rg.next_column()? {
            let kind = self.kinds[c];
            // the value of column c in one row, as f64 (reals, params)
            let real = |lane: &Lane, k: usize, r: &Row| -> f64 {
                let ok = r.status == Status::Ok;
                if c <= n_param {
                    let mut phys = lane.phys.clone();
                    return match c {
                        1 => lane.speeds[k],
                        2 => lane.phys.viscosity,
                        3 => lane.phys.film_width,
                        _ => *(param_spec(l.extra[c - 4]).expect("known").field)(&mut phys),
                    };
                }
                if !ok {
                    return f64::NAN;
                }
                let m = c - n_param - 1;
                let reals = r.m.reals();
                if m < reals.len() {
                    return reals[m];
                }
                // the diagnostics' real columns, in Diagnostics::columns order
                let mut j = reals.len();
                if l.diag.poincare_points > 0 {
                    // period (an int) at j, spread at j + 1
                    if m == j + 1 {
                        return r.diag.spread;
                    }
                    j += 2;
                }
                if l.diag.lyapunov {
                    if m == j {
                        return r.diag.lyapunov.unwrap_or(f64::NAN);
                    }
                    j += 1;
                }
                if l.diag.poincare_points > 0 {
                    j += 1; // motion
                }
                r.diag.amps.get(m - j).copied().unwrap_or(f64::NAN)
            };
            match (kind, col.untyped()) {
                (Kind::Text | Kind::OptText, ColumnWriter::ByteArrayColumnWriter(w)) => {
                    let mut vals = vec![];
                    let mut defs = vec![];
                    for (lane, _, r) in &rows {
                        let v: Option<String> = match (c, kind) {
                            (0, _) => Some(lane.opt.model.name().to_string()),
                            (_, Kind::OptText) => (r.status == Status::Ok).then(|| {
                                crate::observe::lyapunov::motion(r.diag.period, r.diag.lyapunov)
                            }),
                            _ => Some(r.status.name().to_string()),
                        };
                        defs.push(v.is_some() as i16);
                        if let Some(v) = v {
                            vals.push(ByteArray::from(v.into_bytes()));
                        }
                    }
                    let d = (kind == Kind::OptText).then_some(&defs[..]);
                    w.write_batch(&vals, d, None)?;
                }
                (Kind::Param, ColumnWriter::DoubleColumnWriter(w)) => {
                    let vals: Vec<f64> = rows.iter().map(|(a, k, r)| real(a, *k, r)).collect();
                    w.write_batch(&vals, None, None)?;
                }
                (Kind::Real, ColumnWriter::FloatColumnWriter(w)) if self.f32 => {
                    let vals: Vec<f32> =
                        rows.iter().map(|(a, k, r)| real(a, *k, r) as f32).collect();
                    w.write_batch(&vals, None, None)?;
                }
                (Kind::Real, ColumnWriter::DoubleColumnWriter(w)) => {
                    let vals: Vec<f64> = rows.iter().map(|(a, k, r)| real(a, *k, r)).collect();
                    w.write_batch(&vals, None, None)?;
                }
                (Kind::OptInt32, ColumnWriter::Int32ColumnWriter(w)) => {
                    let defs: Vec<i16> = rows
                        .iter()
                        .map(|(_, _, r)| (r.status == Status::Ok) as i16)
                        .collect();
                    let vals: Vec<i32> = rows
                        .iter()
                        .filter(|(_, _, r)| r.status == Status::Ok)
                        .map(|(_, _, r)| r.diag.period as i32)
                        .collect();
                    w.write_batch(&vals, Some(&defs), None)?;
                }
                (Kind::OptInt64, ColumnWriter::Int64ColumnWriter(w)) => {
                    let diverged = |r: &Row| r.status == Status::Diverged;
                    let defs: Vec<i16> = rows.iter().map(|(_, _, r)| diverged(r) as i16).collect();
                    let vals: Vec<i64> = rows
                        .iter()
                        .filter(|(_, _, r)| diverged(r))
                        .map(|(_, _, r)| r.m.diverged_sample as i64)
                        .collect();
                    w.write_batch(&vals, Some(&defs), None)?;
                }
                _ => anyhow::bail!("parquet column {c}: writer of another type than its schema"),
            }
            col.close()?;
            c += 1;
        }
        rg.close()?;
        Ok(())
    }

    pub fn finish(mut self) -> Result<()> {
        if let Some(w) = self.writer.take() {
            w.close()?;
        }
        Ok(())
    }
}
