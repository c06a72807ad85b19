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
    /// what the command needs of the rows beyond the config (section
    /// points, orbits): the run's settings, not the config's
    pub asks: engine::Asks,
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

/// The shard's lanes, where they start among the run's, and how many the
/// run has.
struct Slice {
    lanes: Vec<Lane>,
    first: usize,
    total: usize,
}

/// The backend a job runs on, why `auto` chose it, and how long opening
/// it took.
struct Opened {
    gpu: Option<crate::gpu::Gpu>,
    choice: Option<String>,
    open_s: f64,
}

impl Job<'_> {
    /// Runs `lanes` (all of the run's; the job takes its shard's slice):
    /// the slice, what may not be overwritten, the backend, the
    /// checkpoint, the run, its rows counted, its manifest.
    pub fn run(&self, lanes: Vec<Lane>, hooks: &Hooks) -> Result<Done, Failure> {
        // a streamed file is written beside the output: there must be one
        debug_assert!(self.stream.is_none() || self.output.is_some());
        let slice = self.slice(lanes);
        let hash = self.identity_hash();
        let ck_path = self.output.map(report::checkpoint::path_for);
        self.refuse_overwrites(ck_path.as_deref())?;
        let opened = self.open_backend(&slice.lanes, hooks)?;
        let on_gpu = opened.gpu.is_some();
        let (mut ck, done) = self.open_checkpoint(hash, slice.lanes.len(), on_gpu)?;
        let layout = report::csv_out::Layout::new(
            self.stream.map(|s| s.0).or(self.frame).unwrap_or(&[]),
            false,
            &self.cfg.sim.diag,
            crate::engine::Arithmetic::of(on_gpu, self.cfg.sim.precision).is_f32(),
        );
        let (mut rows_out, done) = self.open_stream(&slice.lanes, &layout, done)?;
        let mut frame = self
            .frame
            .map(|_| report::frame::Frame::for_layout(&layout));
        let t_run = std::time::Instant::now();
        let out = {
            let mut sink = Sinks {
                ck: ck.as_mut(),
                rows: rows_out.as_mut(),
                frame: frame.as_mut().map(|f| (f, &layout)),
                lanes: &slice.lanes,
            };
            self.execute(&slice.lanes, opened.gpu.as_ref(), done, &mut sink, hooks)
        };
        let run_s = t_run.elapsed().as_secs_f64();
        let mut out = match out {
            Ok(o) => o,
            Err(e) => return Err(Self::failed(e, ck_path.as_deref(), ck.as_mut())),
        };
        out.info.backend_choice = opened.choice.clone();
        let t_finish = std::time::Instant::now();
        let (rows, not_ok) = Self::count_rows(rows_out, frame.as_ref(), &out, &slice.lanes)?;
        let finish_s = t_finish.elapsed().as_secs_f64();
        let manifest = self.manifest(
            &slice,
            &out,
            (rows, not_ok),
            hash,
            opened.choice,
            report::manifest::Timings {
                open_backend: opened.open_s,
                run: run_s,
                finish_output: finish_s,
                build_lanes: None,
            },
        );
        Ok(Done {
            lanes: slice.lanes,
            outcome: out,
            manifest,
            frame,
        })
    }

    /// The shard's slice of the lanes. A group (an operating point's
    /// starts) never straddles a shard or a checkpoint block, so each
    /// point's census is whole in one of them.
    fn slice(&self, lanes: Vec<Lane>) -> Slice {
        let total = lanes.len();
        let group = self.group.max(1);
        let points = total / group;
        let (first, lanes) = match self.shard {
            None => (0, lanes),
            Some((i, n)) => {
                let (a, z) = ((i - 1) * points / n * group, i * points / n * group);
                (a, lanes[a..z].to_vec())
            }
        };
        Slice {
            lanes,
            first,
            total,
        }
    }

    /// The config's and command's identity, with what changes a row's
    /// content.
    fn identity_hash(&self) -> u64 {
        config_hash(
            self.cfg,
            &format!(
                "{}{}",
                self.command,
                if self.asks.sections {
                    " (section points kept)"
                } else {
                    ""
                }
            ),
        )
    }

    /// Refused before anything opens: a result or an interrupted run's
    /// checkpoint in the way of a run that was not told to replace it.
    fn refuse_overwrites(&self, ck_path: Option<&Path>) -> Result<(), Failure> {
        if let (Some(output), Some(ck_path)) = (self.output, ck_path)
            && !self.resume
        {
            if ck_path.exists() && !self.force {
                return Err(Failure::Input(format!(
                    "{} holds an interrupted run; pass --resume to continue it or --force to start over",
                    ck_path.display()
                )));
            }
            report::check_writable(output, self.force)?;
        }
        Ok(())
    }

    /// The backend, with `auto`'s choice by the work.
    fn open_backend(&self, lanes: &[Lane], hooks: &Hooks) -> Result<Opened, Failure> {
        let cfg = self.cfg;
        let t = std::time::Instant::now();
        let gpu = crate::session::open_backend_warned(
            cfg,
            self.backend,
            self.adapter,
            self.knobs,
            hooks.warn,
        )?;
        let (gpu, choice) = match (self.backend, gpu) {
            (engine::Backend::Auto, Some(g)) => {
                let steps = engine::estimate_steps(lanes, &cfg.sim);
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
        Ok(Opened {
            gpu,
            choice,
            open_s: t.elapsed().as_secs_f64(),
        })
    }

    /// The checkpoint beside the output, resumed or new, and the lanes it
    /// holds. What its rows are: these lanes, on this backend, in this
    /// precision (known once `auto` has chosen).
    fn open_checkpoint(
        &self,
        hash: u64,
        lanes: usize,
        on_gpu: bool,
    ) -> Result<(Option<report::checkpoint::Checkpoint>, Kept), Failure> {
        let id = report::checkpoint::Identity {
            config_hash: hash,
            lanes,
            shard: self.shard,
            backend: if on_gpu { "gpu" } else { "cpu" },
            precision: crate::engine::Arithmetic::of(on_gpu, self.cfg.sim.precision).rows(),
        };
        Ok(match self.output {
            Some(output) if self.resume => {
                let (ck, done) = report::checkpoint::Checkpoint::resume(output, &id)?;
                (Some(ck), done)
            }
            Some(output) => (
                Some(report::checkpoint::Checkpoint::create(output, &id)?),
                Default::default(),
            ),
            None => (None, Default::default()),
        })
    }

    /// Streamed: the rows file, given the kept lanes' rows; the engine then
    /// only learns which lanes are done.
    fn open_stream<'w>(
        &self,
        lanes: &[Lane],
        layout: &report::csv_out::Layout<'w>,
        done: Kept,
    ) -> Result<(Option<report::stream::RowStream<'w>>, Kept), Failure> {
        match (self.stream, self.output) {
            (Some((_, format)), Some(output)) => {
                let marks = done.keys().map(|&i| (i, Vec::new())).collect();
                let w = report::stream::RowStream::create(
                    output,
                    lanes.len(),
                    layout.clone(),
                    done,
                    format,
                )?;
                Ok((Some(w), marks))
            }
            _ => Ok((None, done)),
        }
    }

    /// The engine's run of the lanes, the done ones skipped.
    fn execute(
        &self,
        lanes: &[Lane],
        gpu: Option<&crate::gpu::Gpu>,
        done: Kept,
        sink: &mut Sinks,
        hooks: &Hooks,
    ) -> anyhow::Result<engine::Outcome> {
        let sim = self.asks.apply(&self.cfg.sim);
        let res = engine::Resumable {
            done,
            block: self.block.div_ceil(self.group.max(1)) * self.group.max(1),
            sink,
            keep_rows: self.stream.is_none() && self.frame.is_none(),
            warn: hooks.warn,
            post: crate::orbit::post_for(&sim),
        };
        engine::execute_resumable(lanes, &sim, gpu, hooks.progress, hooks.stop, res)
    }

    /// A run that failed: the checkpoint synced, and where the finished
    /// lanes are said (an interrupt's typed error kept underneath for the
    /// exit status).
    fn failed(
        e: anyhow::Error,
        ck_path: Option<&Path>,
        ck: Option<&mut report::checkpoint::Checkpoint>,
    ) -> Failure {
        let Some(ck_path) = ck_path else {
            return Failure::Run(e);
        };
        if let Some(ck) = ck {
            ck.sync().ok();
        }
        let interrupted = e.downcast_ref::<crate::stop::Interrupted>().is_some();
        Failure::Run(if interrupted {
            e.context(format!(
                "finished lanes are kept in {}: rerun the same command with --resume to continue",
                ck_path.display()
            ))
        } else {
            e.context(format!(
                "finished lanes are kept in {}; --resume continues after the cause is fixed",
                ck_path.display()
            ))
        })
    }

    /// The rows written and those not ok, wherever they went (the streamed
    /// file finished here).
    fn count_rows(
        rows_out: Option<report::stream::RowStream>,
        frame: Option<&report::frame::Frame>,
        out: &engine::Outcome,
        lanes: &[Lane],
    ) -> Result<(usize, u64), Failure> {
        Ok(match (rows_out, frame) {
            (Some(w), _) => {
                let n = (w.rows as usize, w.not_ok);
                w.finish(lanes)?;
                n
            }
            (None, Some(f)) => {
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
            (None, None) => (
                out.rows.iter().map(|r| r.len()).sum(),
                out.rows
                    .iter()
                    .flatten()
                    .filter(|r| r.status != engine::Status::Ok)
                    .count() as u64,
            ),
        })
    }

    /// The manifest: the run's, with the job's identity, resume, shard and
    /// timings.
    fn manifest(
        &self,
        slice: &Slice,
        out: &engine::Outcome,
        (rows, not_ok): (usize, u64),
        hash: u64,
        choice: Option<String>,
        timings: report::manifest::Timings,
    ) -> Manifest {
        // the settings the run used: the config with the command's asks
        let run = config::Config {
            sim: self.asks.apply(&self.cfg.sim),
            ..self.cfg.clone()
        };
        let mut man = report::manifest::build(
            &run,
            self.command,
            &self
                .output
                .map_or("(in memory)".into(), |o| o.display().to_string()),
            slice.lanes.len(),
            rows,
            &out.info,
        );
        man.config_hash = Some(format!("{hash:016x}"));
        man.resumed = Some(self.resume);
        man.rows_not_ok = Some(not_ok);
        man.backend_choice = Some(choice);
        man.format = Some(
            self.stream
                .map(|s| s.1)
                .unwrap_or(report::stream::Format::Csv),
        );
        man.timings_s = Some(timings);
        man.shard = Some(self.shard.map(|(i, n)| report::manifest::Shard {
            index: i as u64,
            count: n as u64,
            first_lane: slice.first as u64,
            lanes: slice.lanes.len() as u64,
            total_lanes: slice.total as u64,
        }));
        man
    }
}

/// The lanes a checkpoint already holds, with their rows.
type Kept = std::collections::HashMap<usize, Vec<engine::Row>>;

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
