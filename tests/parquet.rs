//! `grid --format parquet`: the rows of the CSV, typed, read back with the
//! parquet crate's own reader and compared value by value with the CSV of
//! the same run: GPU f32 (metrics as FLOAT) and CPU f64 (DOUBLE), the
//! diagnostics, the exponent and a diverged instance's nulls included.

use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;
use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gearlube-gpu"))
}

fn run(args: &[&str], cfg: &Path, out: &Path) {
    let o = bin()
        .arg("grid")
        .arg(cfg)
        .arg("-o")
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn parquet_rows_are_the_csv_rows() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("g.toml");
    // 1e4 Pa s diverges at this step (tests/robust.rs): a row of nulls
    std::fs::write(
        &cfg,
        "[simulation]\ndiscard = 4000\naverage = 2000\nsubsteps = 1\n\
         [diagnostics]\nlyapunov = true\n\
         [grid]\nmodel = [\"DNF\", \"MWF\"]\nspeed_rpm = [1500.0, 2700.0, 6000.0]\n\
         viscosity = [0.1, 0.25, 1e4]\nfriction = [0.05, 0.1]\n",
    )
    .unwrap();
    for backend in ["gpu", "cpu"] {
        let csv = d.path().join(format!("{backend}.csv"));
        let pq = d.path().join(format!("{backend}.parquet"));
        run(&["--backend", backend], &cfg, &csv);
        run(
            &["--backend", backend, "--format", "parquet", "--block", "5"],
            &cfg,
            &pq,
        );
        let mut r = csv::Reader::from_path(&csv).unwrap();
        let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        let records: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
        let reader = SerializedFileReader::new(std::fs::File::open(&pq).unwrap()).unwrap();
        // one row group per block of 5 lanes
        assert_eq!(
            reader.metadata().num_row_groups(),
            records.len().div_ceil(5),
            "{backend}"
        );
        let rows: Vec<parquet::record::Row> = reader
            .get_row_iter(None)
            .unwrap()
            .map(|x| x.unwrap())
            .collect();
        assert_eq!(rows.len(), records.len(), "{backend}");
        let mut nulls = 0;
        for (row, rec) in rows.iter().zip(&records) {
            let cols: Vec<(&String, &Field)> = row.get_column_iter().collect();
            assert_eq!(cols.len(), header.len());
            for ((name, field), (h, text)) in cols.iter().zip(header.iter().zip(rec.iter())) {
                assert_eq!(*name, h);
                let same = match field {
                    Field::Null => {
                        nulls += 1;
                        text.is_empty()
                    }
                    Field::Str(s) => s == text,
                    Field::Int(i) => text.parse::<i32>().ok() == Some(*i),
                    Field::Long(i) => text.parse::<i64>().ok() == Some(*i),
                    // the CSV's digits are the f32's: equal as f32, NaN as NaN
                    Field::Float(x) => {
                        backend == "gpu"
                            && text
                                .parse::<f32>()
                                .is_ok_and(|y| y == *x || (y.is_nan() && x.is_nan()))
                    }
                    Field::Double(x) => text
                        .parse::<f64>()
                        .is_ok_and(|y| y == *x || (y.is_nan() && x.is_nan())),
                    other => panic!("{h}: unexpected {other:?}"),
                };
                assert!(same, "{backend} {h}: parquet {field:?}, CSV {text:?}");
            }
        }
        // the diverged instances' period, motion and diverged_sample
        assert!(nulls > 0, "{backend}: no null in {} rows", rows.len());
    }
}

#[test]
fn parquet_is_refused_where_rows_are_not_plain() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("g.toml");
    std::fs::write(&cfg, "[grid]\nspeed_rpm = [1500.0, 2700.0]\n").unwrap();
    let o = bin()
        .arg("grid")
        .arg(&cfg)
        .args(["--format", "parquet", "--poincare", "-o"])
        .arg(d.path().join("x.parquet"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--format"));
}
