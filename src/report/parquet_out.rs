//! The rows of a plain grid as Apache Parquet (`--format parquet`), for
//! maps that pandas, polars or pyarrow users load: the CSV's columns with
//! types (names and model as text, parameters as doubles, metrics as
//! floats when computed in f32 and doubles in f64, `period` and
//! `diverged_sample` as integers, empty CSV fields as nulls), one row group
//! per finished block, Snappy-compressed, written through the `parquet`
//! crate's own column writers (no Arrow: the rows are already columns of
//! plain numbers).

use super::columns::{Cell, Kind, cell};
use super::csv_out::Layout;
use crate::engine::Row;
use crate::schedule::Lane;
use anyhow::{Context, Result};
use parquet::basic::Compression;
use parquet::column::writer::ColumnWriter;
use parquet::data_type::ByteArray;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use std::sync::Arc;

pub struct ParquetRows {
    writer: Option<SerializedFileWriter<std::fs::File>>,
    f32: bool,
}

impl ParquetRows {
    pub fn create(file: std::fs::File, l: &Layout) -> Result<Self> {
        assert!(!l.sweep, "parquet output is for grid rows");
        let real = if l.f32 { "FLOAT" } else { "DOUBLE" };
        let fields: Vec<String> = l
            .columns
            .iter()
            .map(|c| (&c.name, c.kind))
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
        while let Some(mut col) = rg.next_column()? {
            let column = &l.columns[c];
            let kind = column.kind;
            let cells: Vec<Cell> = rows
                .iter()
                .map(|(lane, k, r)| cell(column.source, lane, *k, r))
                .collect();
            let real = |x: &Cell| match x {
                Cell::Param(v) | Cell::Real(v) => *v,
                _ => f64::NAN,
            };
            // absent values are nulls: a definition level of 0
            let defs: Vec<i16> = cells.iter().map(|x| (*x != Cell::Empty) as i16).collect();
            let optional = matches!(kind, Kind::OptText | Kind::OptInt32 | Kind::OptInt64);
            let d = optional.then_some(&defs[..]);
            match (kind, col.untyped()) {
                (Kind::Text | Kind::OptText, ColumnWriter::ByteArrayColumnWriter(w)) => {
                    let vals: Vec<ByteArray> = cells
                        .into_iter()
                        .filter_map(|x| match x {
                            Cell::Text(t) => Some(ByteArray::from(t)),
                            Cell::Owned(t) => Some(ByteArray::from(t.into_bytes())),
                            _ => None,
                        })
                        .collect();
                    w.write_batch(&vals, d, None)?;
                }
                (Kind::Param, ColumnWriter::DoubleColumnWriter(w)) => {
                    let vals: Vec<f64> = cells.iter().map(real).collect();
                    w.write_batch(&vals, None, None)?;
                }
                (Kind::Real, ColumnWriter::FloatColumnWriter(w)) if self.f32 => {
                    let vals: Vec<f32> = cells.iter().map(|x| real(x) as f32).collect();
                    w.write_batch(&vals, None, None)?;
                }
                (Kind::Real, ColumnWriter::DoubleColumnWriter(w)) => {
                    let vals: Vec<f64> = cells.iter().map(real).collect();
                    w.write_batch(&vals, None, None)?;
                }
                (Kind::OptInt32, ColumnWriter::Int32ColumnWriter(w)) => {
                    let vals: Vec<i32> = cells
                        .iter()
                        .filter_map(|x| match x {
                            Cell::Int(n) => Some(*n as i32),
                            _ => None,
                        })
                        .collect();
                    w.write_batch(&vals, d, None)?;
                }
                (Kind::OptInt64, ColumnWriter::Int64ColumnWriter(w)) => {
                    let vals: Vec<i64> = cells
                        .iter()
                        .filter_map(|x| match x {
                            Cell::Int(n) => Some(*n as i64),
                            _ => None,
                        })
                        .collect();
                    w.write_batch(&vals, d, None)?;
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
