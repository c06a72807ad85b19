//! The rows CSV written while the run goes: each finished block's rows are
//! formatted (in parallel) and appended in lane order, then dropped, so a
//! million-lane grid holds one block of rows, not all of them, and its
//! output costs no pass of its own at the end. The file grows under a
//! temporary name and is renamed into place when the last lane is written:
//! an interrupted run leaves no result under the final name.

use super::csv_out::{self, Layout};
use crate::engine::{Row, Status};
use crate::schedule::Lane;
use anyhow::{Context, Result};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The file's format: CSV, or Apache Parquet (report::parquet_out).
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Csv,
    Parquet,
}

enum Out {
    Csv(std::io::BufWriter<std::fs::File>),
    Parquet(super::parquet_out::ParquetRows),
}

pub struct RowStream<'a> {
    /// how many lanes the run has
    total: usize,
    layout: Layout<'a>,
    path: PathBuf,
    tmp: PathBuf,
    file: Option<Out>,
    /// the next lane to write
    cursor: usize,
    /// lanes from the checkpoint, written when the cursor reaches them
    done: HashMap<usize, Vec<Row>>,
    pub rows: u64,
    pub not_ok: u64,
}

impl<'a> RowStream<'a> {
    pub fn create(
        path: &Path,
        total: usize,
        layout: Layout<'a>,
        done: HashMap<usize, Vec<Row>>,
        format: Format,
    ) -> Result<Self> {
        let tmp = super::sibling(
            path,
            match format {
                Format::Csv => ".csv.tmp",
                Format::Parquet => ".parquet.tmp",
            },
        );
        let f = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot create {}", tmp.display()))?;
        let file = match format {
            Format::Csv => {
                let mut w = std::io::BufWriter::with_capacity(1 << 22, f);
                w.write_all(&csv_out::header_line(&layout))?;
                Out::Csv(w)
            }
            Format::Parquet => Out::Parquet(super::parquet_out::ParquetRows::create(f, &layout)?),
        };
        Ok(RowStream {
            total,
            layout,
            path: path.to_path_buf(),
            tmp,
            file: Some(file),
            cursor: 0,
            done,
            rows: 0,
            not_ok: 0,
        })
    }

    /// Writes every lane from the cursor up to (not including) `end`, taking
    /// them from `block` (lane indices and rows) or the checkpoint.
    fn write_upto(
        &mut self,
        lanes: &[Lane],
        end: usize,
        block: &[usize],
        rows: &[&[Row]],
    ) -> Result<()> {
        let mut items: Vec<(usize, &[Row])> = Vec::with_capacity(end - self.cursor);
        let mut b = 0;
        for i in self.cursor..end {
            while b < block.len() && block[b] < i {
                b += 1;
            }
            let r: &[Row] = if b < block.len() && block[b] == i {
                rows[b]
            } else {
                self.done
                    .get(&i)
                    .map(|v| v.as_slice())
                    .with_context(|| format!("lane {i} was neither run nor kept"))?
            };
            items.push((i, r));
        }
        for (_, r) in &items {
            self.rows += r.len() as u64;
            self.not_ok += r.iter().filter(|x| x.status != Status::Ok).count() as u64;
        }
        match self.file.as_mut().expect("open until finished") {
            Out::Csv(file) => {
                for part in csv_out::lines(lanes, &items, &self.layout) {
                    file.write_all(&part)?;
                }
            }
            Out::Parquet(p) => p.write(lanes, &items, &self.layout)?,
        }
        for i in self.cursor..end {
            self.done.remove(&i);
        }
        self.cursor = end;
        Ok(())
    }

    /// A finished block: its lanes and every kept lane before them go out.
    /// `all`: the run's lanes; `lanes`, `rows`: the block's.
    pub fn block(&mut self, all: &[Lane], lanes: &[usize], rows: &[&[Row]]) -> Result<()> {
        match lanes.last() {
            Some(&last) => self.write_upto(all, last + 1, lanes, rows),
            None => Ok(()),
        }
    }

    /// The kept lanes after the last block, then the file under its name.
    pub fn finish(mut self, all: &[Lane]) -> Result<()> {
        debug_assert_eq!(all.len(), self.total);
        self.write_upto(all, self.total, &[], &[])?;
        match self.file.take().expect("open until finished") {
            Out::Csv(file) => {
                file.into_inner()
                    .map_err(|e| e.into_error())
                    .with_context(|| format!("cannot write {}", self.tmp.display()))?;
            }
            Out::Parquet(p) => p
                .finish()
                .with_context(|| format!("cannot write {}", self.tmp.display()))?,
        }
        std::fs::rename(&self.tmp, &self.path).with_context(|| {
            format!(
                "cannot move {} to {}",
                self.tmp.display(),
                self.path.display()
            )
        })?;
        Ok(())
    }
}

impl Drop for RowStream<'_> {
    /// Not finished (an error or an interrupt): no partial file is left.
    fn drop(&mut self) {
        if self.file.take().is_some() {
            std::fs::remove_file(&self.tmp).ok();
        }
    }
}
