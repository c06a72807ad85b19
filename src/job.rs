//! A grid or sweep run on the library side (`Job`): the CLI parses its
//! arguments into one, shows its progress and warnings, turns signals into
//! its stop, and writes what comes back; a program that embeds the library
//! does the same without the CLI.

use crate::config;
use crate::engine::{self, Backend};
use crate::knobs::Knobs;
use crate::report;
use crate::report::manifest::Manifest;
use crate::schedule::Lane;
use crate::session::Failure;
use std::path::Path;

/// The config's identity for checkpoints and shards (the command, with
/// what changes a row's content, such as `--poincare`).
pub fn config_hash(cfg: &config::Config, command: &str) -> u64 {
    let text = toml::to_string(&cfg.raw).unwrap_or_default();
    report::checkpoint::fnv1a(format!("{command}\n{text}").as_bytes())
}

/// A run of grid or sweep lanes with checkpointing and sharding, as the
/// CLI makes it: the shard's slice, the checkpoint (resumed or new), the
/// backend (`auto`'s choice by the work), the streamed rows. What it runs
/// on and how it shows itself come from the caller (`Hooks`); nothing here
/// reads the environment, handles a signal or prints.
pub struct Job<'a> {
    pub cfg: &'a config::Config,
    /// "grid" or "sweep" (the manifest's, the checkpoint's identity)
    pub command: &'a str,
    /// where the rows go, with the checkpoint beside it; None: the rows
    /// stay in memory (`frame` or the outcome) and nothing is checkpointed
    /// (no resume, no shards)
    pub output: Option<&'a Path>,
    pub backend: Backend,
    pub adapter: Option<&'a str>,
    pub knobs: &'a Knobs,
    /// overwrite finished work (and an interrupted run's checkpoint)
    pub force: bool,
    /// go on from the checkpoint beside `output`
    pub resume: bool,
    /// slice I of N (1-based) of the lanes
    pub shard: Option<(usize, usize)>,
    /// lanes per checkpointed block
    pub block: usize,
    /// lanes that must stay together (an operating point's starts)
    pub group: usize,
    /// the extra columns of a rows file written to `output` while the run
    /// goes (report::stream), and its format; the outcome then holds no rows
    pub stream: Option<(&'a [&'static str], report::stream::Format)>,
    /// the rows as columns (`report::frame`) built block by block while
    /// the run goes, with these extra columns; the outcome then holds no
    /// rows
    pub frame: Option<&'a [&'static str]>,
}

/// How a job shows itself and when it stops.
pub struct Hooks<'a> {
    /// samples done, of the total
    pub progress: engine::Progress<'a>,
    /// true: stop after the chunk in flight (the checkpoint keeps the rest)
    pub stop: &'a (dyn Fn() -> bool + Sync),
    /// each warning as it arises
    pub warn: &'a dyn Fn(&str),
}

/// What a job ran (the shard's lanes), how it went and its manifest.
pub struct Done {
    pub lanes: Vec<Lane>,
    pub outcome: engine::Outcome,
    pub manifest: Manifest,
    /// the rows as columns, when the job asked for them
    pub frame: Option<report::frame::Frame>,
}

impl Job<'_> {
    /// Runs `lanes` (all of the run's; the job takes its shard's slice).
    pub fn run(&self, lanes: Vec<Lane>, hooks: &Hooks) -> Result<Done, Failure> {
        let Job {
            cfg,
            command,
            output,
            force,
            group,
            stream,
            ..
        } = *self;
        // a streamed file is written beside the output: there must be one
        debug_assert!(stream.is_none() || output.is_some());
        let total_lanes = lanes.len();
        // a group (an operating point's starts) never straddles a shard or a
        // checkpoint block, so each point's census is whole in one of them
        let group = group.max(1);
        let points = total_lanes / group;
        let (first, lanes) = match self.shard {
            None => (0, lanes),
            Some((i, n)) => {
                let (a, z) = ((i - 1) * points / n * group, i * points / n * group);
                (a, lanes[a..z].to_vec())
            }
        };
        let hash = config_hash(
            cfg,
            &format!(
                "{command}{}",
                if cfg.sim.keep_sections {
                    " (section points kept)"
                } else {
                    ""
                }
            ),
        );
        let ck_path = output.map(report::checkpoint::path_for);
        // refused before anything opens: a result or an interrupted run's
        // checkpoint in the way of a run that was not told to replace it
        if let (Some(output), Some(ck_path)) = (output, &ck_path)
            && !self.resume
        {
            if ck_path.exists() && !force {
                return Err(Failure::Input(format!(
                    "{} holds an interrupted run; pass --resume to continue it or --force to start over",
                    ck_path.display()
                )));
            }
            report::check_writable(output, force)?;
        }
        let t_backend = std::time::Instant::now();
        let gpu = crate::session::open_backend_warned(
            cfg,
            self.backend,
            self.adapter,
            self.knobs,
            hooks.warn,
        )?;
        let (gpu, choice) = match (self.backend, gpu) {
            (engine::Backend::Auto, Some(g)) => {
                let steps = engine::estimate_steps(&lanes, &cfg.sim);
                let (g, why) = engine::auto_by_work(
                    g,
                    lanes.len(),
                    steps,
                    cfg.sim.precision,
                    self.knobs.require_gpu,
                );
                (g, Some(why))
            }
            (_, g) => (g, None),
        };
        let backend_s = t_backend.elapsed().as_secs_f64();
        // what a checkpoint's rows are: these lanes, on this backend, in
        // this precision (known once `auto` has chosen)
        let id = report::checkpoint::Identity {
            config_hash: hash,
            lanes: lanes.len(),
            shard: self.shard,
            backend: if gpu.is_some() { "gpu" } else { "cpu" },
            precision: if gpu.is_some() && cfg.sim.precision == config::Precision::F32 {
                "f32"
            } else {
                "f64"
            },
        };
        let (mut ck, mut done) = match output {
            Some(output) if self.resume => {
                let (ck, done) = report::checkpoint::Checkpoint::resume(output, &id)?;
                (Some(ck), done)
            }
            Some(output) => (
                Some(report::checkpoint::Checkpoint::create(output, &id)?),
                Default::default(),
            ),
            None => (None, Default::default()),
        };
        let layout = report::csv_out::Layout::new(
            stream.map(|s| s.0).or(self.frame).unwrap_or(&[]),
            false,
            &cfg.sim.diag,
            gpu.is_some() && cfg.sim.precision == config::Precision::F32,
        );
        // streamed: the kept lanes go to the writer, the engine only learns
        // which they are
        let mut rows_out = match (stream, output) {
            (Some((_, format)), Some(output)) => {
                let kept: std::collections::HashMap<usize, Vec<engine::Row>> =
                    std::mem::take(&mut done);
                done = kept.keys().map(|&i| (i, Vec::new())).collect();
                Some(report::stream::RowStream::create(
                    output,
                    lanes.len(),
                    layout.clone(),
                    kept,
                    format,
                )?)
            }
            _ => None,
        };
        let mut frame = self
            .frame
            .map(|_| report::frame::Frame::for_layout(&layout));
        let mut sink = Sinks {
            ck: ck.as_mut(),
            rows: rows_out.as_mut(),
            frame: frame.as_mut().map(|f| (f, &layout)),
            lanes: &lanes,
        };
        let res = engine::Resumable {
            done,
            block: self.block.div_ceil(group) * group,
            sink: &mut sink,
            keep_rows: stream.is_none() && self.frame.is_none(),
            warn: hooks.warn,
            post: crate::orbit::post_for(&cfg.sim),
        };
        let t_run = std::time::Instant::now();
        let out = engine::execute_resumable(
            &lanes,
            &cfg.sim,
            gpu.as_ref(),
            hooks.progress,
            hooks.stop,
            res,
        );
        let run_s = t_run.elapsed().as_secs_f64();
        let out = out.map(|mut o| {
            o.info.backend_choice = choice.clone();
            o
        });
        let out = match out {
            Ok(o) => o,
            Err(e) => {
                let Some(ck_path) = ck_path else {
                    return Err(Failure::Run(e));
                };
                if let Some(ck) = ck.as_mut() {
                    ck.sync().ok();
                }
                let interrupted = e.downcast_ref::<crate::stop::Interrupted>().is_some();
                return Err(Failure::Run(if interrupted {
                    // the context keeps the typed error underneath for the exit status
                    e.context(format!(
                    "finished lanes are kept in {}: rerun the same command with --resume to continue",
                    ck_path.display()
                ))
                } else {
                    e.context(format!(
                    "finished lanes are kept in {}; --resume continues after the cause is fixed",
                    ck_path.display()
                ))
                }));
            }
        };
        let t_finish = std::time::Instant::now();
        let (rows, not_ok): (usize, u64) = match rows_out {
            Some(w) => {
                let n = (w.rows as usize, w.not_ok);
                w.finish(&lanes)?;
                n
            }
            None if frame.is_some() => {
                let f = frame.as_ref().expect("a frame");
                let not_ok = match f.column("status") {
                    Some(report::frame::Values::Text {
                        codes, categories, ..
                    }) => codes
                        .iter()
                        .filter(|&&c| c < 0 || categories[c as usize] != "ok")
                        .count() as u64,
                    _ => 0,
                };
                (f.rows(), not_ok)
            }
            None => (
                out.rows.iter().map(|r| r.len()).sum(),
                out.rows
                    .iter()
                    .flatten()
                    .filter(|r| r.status != engine::Status::Ok)
                    .count() as u64,
            ),
        };
        let finish_s = t_finish.elapsed().as_secs_f64();
        let mut man = report::manifest::build(
            cfg,
            command,
            &output.map_or("(in memory)".into(), |o| o.display().to_string()),
            lanes.len(),
            rows,
            &out.info,
        );
        man.config_hash = Some(format!("{hash:016x}"));
        man.resumed = Some(self.resume);
        man.rows_not_ok = Some(not_ok);
        man.backend_choice = Some(choice);
        man.format = Some(stream.map(|s| s.1).unwrap_or(report::stream::Format::Csv));
        man.timings_s = Some(report::manifest::Timings {
            open_backend: backend_s,
            run: run_s,
            finish_output: finish_s,
            build_lanes: None,
        });
        man.shard = Some(self.shard.map(|(i, n)| report::manifest::Shard {
            index: i as u64,
            count: n as u64,
            first_lane: first as u64,
            lanes: lanes.len() as u64,
            total_lanes: total_lanes as u64,
        }));
        Ok(Done {
            lanes,
            outcome: out,
            manifest: man,
            frame,
        })
    }
}

/// The checkpoint (each lane) and, when streamed, the rows CSV (each block).
struct Sinks<'c, 'w> {
    ck: Option<&'c mut report::checkpoint::Checkpoint>,
    rows: Option<&'c mut report::stream::RowStream<'w>>,
    /// the columns in memory, and their layout
    frame: Option<(
        &'c mut report::frame::Frame,
        &'c report::csv_out::Layout<'w>,
    )>,
    lanes: &'c [Lane],
}

impl engine::LaneSink for Sinks<'_, '_> {
    fn lane(&mut self, i: usize, rows: &[engine::Row]) -> anyhow::Result<()> {
        match self.ck.as_mut() {
            Some(ck) => ck.append(i, rows),
            None => Ok(()),
        }
    }
    fn block(&mut self, lanes: &[usize], rows: &[&[engine::Row]]) -> anyhow::Result<()> {
        if let Some(ck) = self.ck.as_mut() {
            ck.sync()?;
        }
        // without a checkpoint every block is run, in lane order
        if let Some((f, layout)) = self.frame.as_mut() {
            let items: Vec<(usize, &[engine::Row])> =
                lanes.iter().copied().zip(rows.iter().copied()).collect();
            f.push(self.lanes, &items, layout);
        }
        match self.rows.as_mut() {
            Some(w) => w.block(self.lanes, lanes, rows),
            None => Ok(()),
        }
    }
}
