//! The `planemvs` command line: a thin shell over the library.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use planemvs::dataset::{self, Layout, OpenOptions, RecordingWriter, Summary, WriterOptions};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "planemvs",
    version,
    about = "Streaming, real-time 3D plane reconstruction from posed video (PlaneMVS)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Describe a sequence: layout, frames, resolution, intrinsics, trajectory, depth coverage.
    Info {
        #[command(flatten)]
        source: SourceArgs,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Convert any readable layout into the project's recording layout.
    Convert {
        #[command(flatten)]
        source: SourceArgs,
        /// Output directory (created).
        out: PathBuf,
        /// Store colour as PNG instead of JPEG.
        #[arg(long)]
        png: bool,
        /// JPEG quality (1–100).
        #[arg(long, default_value_t = 92)]
        jpeg_quality: u8,
        /// First frame index to convert.
        #[arg(long, default_value_t = 0)]
        start: usize,
        /// Number of frames to convert (all by default).
        #[arg(long)]
        frames: Option<usize>,
        /// Name / provenance line stored in the manifest.
        #[arg(long)]
        name: Option<String>,
    },
    /// Evaluate a stage against the sequence's ground truth (the paper's metrics).
    Eval {
        #[command(flatten)]
        source: SourceArgs,
        /// Stage to evaluate.
        #[arg(long, default_value = "mvs")]
        stage: planemvs::eval::runner::Stage,
        /// Evaluate at most this many target frames (spread over the sequence).
        #[arg(long)]
        frames: Option<usize>,
        /// Most source views per target.
        #[arg(long, default_value_t = 2)]
        sources: usize,
        /// Write per-frame pictures (colour | depth | GT | error) into this directory.
        #[arg(long)]
        dump: Option<PathBuf>,
        /// MVS settings as JSON (any subset of the fields; the rest keep their defaults).
        #[arg(long)]
        mvs_config: Option<PathBuf>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Render a synthetic piecewise-planar room with exact ground truth into a recording.
    Synth {
        /// Scene and trajectory seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Number of frames (30 Hz).
        #[arg(long, default_value_t = 90)]
        frames: usize,
        /// Image width.
        #[arg(long, default_value_t = 640)]
        width: u32,
        /// Image height.
        #[arg(long, default_value_t = 480)]
        height: u32,
        /// Sensor noise, 8-bit levels (standard deviation).
        #[arg(long, default_value_t = 2.0)]
        noise: f32,
        /// Store colour as PNG instead of JPEG.
        #[arg(long)]
        png: bool,
        /// JPEG quality (1–100).
        #[arg(long, default_value_t = 90)]
        jpeg_quality: u8,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
    },
}

/// Where frames come from: a sequence directory with an optional forced layout and intrinsics.
#[derive(Args)]
struct SourceArgs {
    /// Sequence directory (any supported layout).
    path: PathBuf,
    /// Force a layout: recording, 7scenes, tum, scannet, dvmvs (detected by default).
    #[arg(long)]
    format: Option<Layout>,
    /// Override intrinsics as `fx,fy,cx,cy` (pixels, for the colour image size).
    #[arg(long, value_parser = parse_intrinsics)]
    intrinsics: Option<[f64; 4]>,
}

impl SourceArgs {
    fn open(&self) -> Result<Box<dyn dataset::FrameSource>> {
        dataset::open(
            &self.path,
            OpenOptions {
                layout: self.format,
                intrinsics: self.intrinsics,
            },
        )
        .with_context(|| format!("opening {}", self.path.display()))
    }
}

fn parse_intrinsics(s: &str) -> Result<[f64; 4], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{t}` is not a number"))
        })
        .collect::<Result<_, _>>()?;
    <[f64; 4]>::try_from(v)
        .map_err(|v| format!("expected fx,fy,cx,cy (4 numbers), got {}", v.len()))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Info { source, json } => info(&source, json),
        Command::Convert {
            source,
            out,
            png,
            jpeg_quality,
            start,
            frames,
            name,
        } => {
            let colour = if png {
                dataset::recording::ColourFormat::Png
            } else {
                dataset::recording::ColourFormat::Jpeg(jpeg_quality.clamp(1, 100))
            };
            convert(
                &source,
                &out,
                colour,
                start..frames.map_or(usize::MAX, |n| start.saturating_add(n)),
                name,
            )
        }
        Command::Eval {
            source,
            stage,
            frames,
            sources,
            dump,
            mvs_config,
            json,
        } => {
            let seq = source.open()?;
            let mvs = match &mvs_config {
                Some(path) => {
                    let text = std::fs::read_to_string(path)
                        .with_context(|| format!("reading {}", path.display()))?;
                    serde_json::from_str(&text)
                        .with_context(|| format!("parsing {}", path.display()))?
                }
                None => planemvs::mvs::MvsConfig::default(),
            };
            let options = planemvs::eval::runner::EvalOptions {
                stage,
                max_frames: frames,
                select: planemvs::select::SelectConfig {
                    max_sources: sources.max(1),
                    ..Default::default()
                },
                mvs,
                dump_dir: dump,
            };
            let report =
                planemvs::eval::runner::evaluate(seq.as_ref(), &options, |done, total| {
                    if !json {
                        eprint!("\revaluated {done}/{total}");
                    }
                })?;
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                eprintln!();
                let d = &report.depth_pixel;
                println!(
                    "frames           {} ({} without a source, {} failed)",
                    report.frames, report.no_source, report.failed
                );
                println!(
                    "depth (pixel)    AbsRel {:.3}  SqRel {:.3}  RMSE {:.3}  RMSE_log {:.3}  δ1 {:.3}  δ2 {:.3}  δ3 {:.3}",
                    d.abs_rel, d.sq_rel, d.rmse, d.rmse_log, d.delta1, d.delta2, d.delta3
                );
                let t = &report.mvs_timings_ms;
                println!(
                    "time per frame   {:.1} ms (features {:.1}, cost volume {:.1}, aggregation {:.1}, refinement {:.1}, upsampling {:.1})",
                    report.ms_per_frame,
                    t.features_ms,
                    t.cost_volume_ms,
                    t.aggregation_ms,
                    t.refinement_ms,
                    t.upsampling_ms
                );
            }
            Ok(if report.failed > 0 {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            })
        }
        Command::Synth {
            seed,
            frames,
            width,
            height,
            noise,
            png,
            jpeg_quality,
            out,
        } => {
            if out.join(dataset::recording::MANIFEST).exists() {
                bail!(
                    "{} already holds a recording; choose a new directory",
                    out.display()
                );
            }
            let mut config =
                planemvs::synth::SynthConfig::new(seed, frames).with_size(width, height);
            config.noise_sigma = noise;
            let colour = if png {
                dataset::recording::ColourFormat::Png
            } else {
                dataset::recording::ColourFormat::Jpeg(jpeg_quality.clamp(1, 100))
            };
            let started = std::time::Instant::now();
            let manifest = planemvs::synth::write_recording(config, &out, colour)?;
            println!(
                "wrote {frames} synthetic frames (seed {seed}, {width}x{height}) to {} in {:.1} s",
                manifest.display(),
                started.elapsed().as_secs_f64()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn info(args: &SourceArgs, json: bool) -> Result<ExitCode> {
    let source = args.open()?;
    let s = Summary::compute(source.as_ref())?;
    if json {
        let v = serde_json::json!({
            "layout": s.layout, "frames": s.frames, "width": s.width, "height": s.height,
            "fx": s.fx, "fy": s.fy, "cx": s.cx, "cy": s.cy,
            "trajectory_m": s.trajectory_m, "mean_baseline_m": s.mean_baseline_m,
            "depth_coverage": s.depth_coverage,
        });
        println!("{v}");
    } else {
        println!("path             {}", args.path.display());
        println!("layout           {}", s.layout);
        println!(
            "frames           {} ({} skipped while indexing)",
            s.frames, s.skipped
        );
        println!("resolution       {}×{}", s.width, s.height);
        println!(
            "intrinsics       fx {:.3}  fy {:.3}  cx {:.3}  cy {:.3}",
            s.fx, s.fy, s.cx, s.cy
        );
        println!("trajectory       {:.3} m", s.trajectory_m);
        println!(
            "mean baseline    {:.4} m between consecutive frames",
            s.mean_baseline_m
        );
        println!(
            "depth coverage   {:.1} % valid pixels",
            100.0 * s.depth_coverage
        );
        if s.depth_errors > 0 {
            println!(
                "depth errors     {} frames failed to decode",
                s.depth_errors
            );
        }
    }
    for skip in source.skipped() {
        eprintln!("skipped {}: {}", skip.what, skip.reason);
    }
    Ok(ExitCode::SUCCESS)
}

fn convert(
    args: &SourceArgs,
    out: &Path,
    colour: dataset::recording::ColourFormat,
    range: std::ops::Range<usize>,
    name: Option<String>,
) -> Result<ExitCode> {
    let source = args.open()?;
    if out.join(dataset::recording::MANIFEST).exists() {
        bail!(
            "{} already holds a recording; choose a new directory",
            out.display()
        );
    }
    let range = range.start..range.end.min(source.len());
    let name = name.unwrap_or_else(|| {
        format!(
            "converted from {} ({})",
            args.path.display(),
            source.layout()
        )
    });
    let mut writer = RecordingWriter::create(
        out,
        &name,
        source.intrinsics(),
        WriterOptions {
            colour,
            ..WriterOptions::default()
        },
    )?;
    let mut failed = 0usize;
    for i in range {
        let frame = match source.read(i) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("skipping frame index {i}: {e}");
                failed += 1;
                continue;
            }
        };
        let gt = source.ground_truth(i)?;
        writer.write(&frame, gt.as_ref())?;
    }
    if let Some(planes) = source.world_planes() {
        writer.set_world_planes(planes.to_vec());
    }
    let written = writer.frames_written();
    let manifest = writer.finish()?;
    println!(
        "wrote {written} frames to {} ({failed} failed, {} skipped while indexing)",
        manifest.display(),
        source.skipped().len()
    );
    Ok(if failed > 0 {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}
