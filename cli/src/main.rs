//! `quadmanip`: command-line runner of the QMS simulator.
//!
//! `quadmanip paper --controller dob|fmrlc [--gains paper|tuned] [--noise on|off] [--seed N]
//! [--log-hz H] [--plant FILE.toml] --out DIR` runs the paper's §5 scenario and writes
//! `DIR/trajectory.csv`, `DIR/summary.json` and a table on stdout.

mod tables;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use clap::{Parser, Subcommand, ValueEnum};
use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::control::{ControllerKind, DobGains, FmrlcGains, GainPreset, eq33_check};
use quadmanip_core::env::{ActionMode, EnvConfig, SeedStream};
use quadmanip_core::eval::evaluate_reference;
use quadmanip_core::scenario::{ScenarioConfig, run_controller, run_dob, write_trajectory_csv};
use quadmanip_core::task::TaskKind;
use quadmanip_core::{Error, Model, PlantConfig, bench};

#[derive(Parser)]
#[command(
    name = "quadmanip",
    version,
    about = "Quadrotor Manipulation System simulator"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum Controller {
    /// The disturbance-observer controller of the paper (Fig. 3, eqs. 15–21).
    Dob,
    /// Fuzzy model reference learning control (Layne–Passino), the paper's comparison.
    Fmrlc,
}

#[derive(Clone, Copy, ValueEnum)]
enum Gains {
    /// Table 1 of the paper.
    Paper,
    /// Gains tuned for the qms plant.
    Tuned,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum OnOff {
    On,
    Off,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluates the reference policy on seeded episodes of an environment.
    Eval {
        /// Task id: Reach-v1, PickPlace-v1, Track-v1, Trajectory-v0 (or quadmanip/…).
        #[arg(long)]
        task: String,
        /// Action mode: motor, dob, setpoint, residual (default: dob for --policy dob, setpoint for
        /// fmrlc).
        #[arg(long)]
        action_mode: Option<String>,
        /// Policy: dob (the analytic DOB reference in the action mode) or fmrlc (FMRLC
        /// tracking the reference set points; setpoint mode).
        #[arg(long, default_value = "dob")]
        policy: String,
        /// Episodes.
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Configuration overrides as a JSON object, e.g. '{"noise": {"enabled": true}}'.
        /// Episodes come from the held-out evaluation stream unless it sets `seed_stream`.
        #[arg(long, default_value = "{}")]
        set: String,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Throughput of the batch: env and physics steps/s per batch size, mode and threads.
    Bench {
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Seconds per measurement (each is the median of 5).
        #[arg(long, default_value_t = 0.2)]
        seconds: f64,
        /// Batch sizes.
        #[arg(long, value_delimiter = ',', default_value = "1,64,1024,4096")]
        sizes: Vec<usize>,
    },
    /// Renders a frame of an environment (binary PPM) after some reference-policy steps.
    Render {
        /// Task id.
        #[arg(long, default_value = "PickPlace-v1")]
        task: String,
        /// Action mode.
        #[arg(long, default_value = "setpoint")]
        action_mode: String,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Reference-policy steps before the frame.
        #[arg(long, default_value_t = 50)]
        steps: usize,
        /// Width.
        #[arg(long, default_value_t = 480)]
        width: usize,
        /// Height.
        #[arg(long, default_value_t = 360)]
        height: usize,
        /// Output file (.ppm).
        #[arg(long)]
        out: PathBuf,
    },
    /// Checks a DOB gain preset against the design constraints of eq. (33) at the
    /// configurations of the paper scenario (with and without the payload).
    Gains {
        /// Gain preset.
        #[arg(long, value_enum, default_value = "tuned")]
        gains: Gains,
        /// DOB gains (TOML); overrides --gains.
        #[arg(long)]
        gains_file: Option<PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// The paper's §5 scenario: 70 s, pick 150 g at 15 s, release at 55 s.
    Paper {
        /// Controller.
        #[arg(long, value_enum, default_value = "dob")]
        controller: Controller,
        /// Gain preset.
        #[arg(long, value_enum, default_value = "tuned")]
        gains: Gains,
        /// Measurement noise N(1e-3, 5e-3) on every measured position and angle.
        #[arg(long, value_enum, default_value = "on")]
        noise: OnOff,
        /// Seed of the noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Rows per second in trajectory.csv (1000 logs every physics step).
        #[arg(long, default_value_t = 100.0)]
        log_hz: f64,
        /// DOB gains (TOML, the fields of `DobGains`); overrides --gains.
        #[arg(long)]
        gains_file: Option<PathBuf>,
        /// FMRLC parameters (TOML, the fields of `FmrlcGains`); default: the qms design.
        #[arg(long)]
        fmrlc_file: Option<PathBuf>,
        /// Plant configuration (TOML); default: the qms preset.
        #[arg(long)]
        plant: Option<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
}

fn preset(g: Gains) -> (GainPreset, &'static str) {
    match g {
        Gains::Paper => (GainPreset::Paper, "paper"),
        Gains::Tuned => (GainPreset::Tuned, "tuned"),
    }
}

fn env_config(task: &str, mode: &str, set: &str) -> Result<EnvConfig, Error> {
    let task: TaskKind = task.parse()?;
    let mode: ActionMode = mode.parse()?;
    let ov: serde_json::Value = serde_json::from_str(set).map_err(|e| Error::InvalidInput {
        name: "--set".into(),
        reason: format!("not a JSON object: {e}"),
    })?;
    EnvConfig::with_overrides(task, mode, &ov)
}

/// Whether the JSON object `set` (already accepted by [`env_config`]) has the top-level `key`.
fn overrides_key(set: &str, key: &str) -> bool {
    serde_json::from_str::<serde_json::Value>(set).is_ok_and(|v| v.get(key).is_some())
}

fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Eval {
            task,
            action_mode,
            policy,
            episodes,
            seed,
            set,
            threads,
            json,
        } => {
            let kind: ControllerKind = policy.parse().map_err(|_| Error::InvalidInput {
                name: "--policy".into(),
                reason: format!("unknown policy `{policy}` (known: dob, fmrlc)"),
            })?;
            if episodes == 0 || episodes > 1_000_000 {
                return Err(Error::InvalidInput {
                    name: "--episodes".into(),
                    reason: "must be in 1..=1000000".into(),
                });
            }
            let mode = action_mode.unwrap_or_else(|| match kind {
                ControllerKind::Dob => "dob".into(),
                ControllerKind::Fmrlc => "setpoint".into(),
            });
            if kind == ControllerKind::Fmrlc && mode != "setpoint" {
                return Err(Error::InvalidInput {
                    name: "--action-mode".into(),
                    reason: format!("--policy fmrlc tracks set points: use setpoint, not `{mode}`"),
                });
            }
            let mut cfg = env_config(&task, &mode, &set)?;
            cfg.controller = kind;
            // Evaluation draws held-out episodes unless the overrides choose the stream.
            if !overrides_key(&set, "seed_stream") {
                cfg.seed_stream = SeedStream::Eval;
            }
            let pool = threads.map(Batch::thread_pool).transpose()?;
            let t0 = std::time::Instant::now();
            let r = evaluate_reference(cfg, episodes, seed, 256, pool)?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&r).map_err(|e| Error::Parse(e.to_string()))?
                );
            } else {
                println!(
                    "{} / {} / policy {}: {} episodes, seed {} ({:.1} s)",
                    r.task,
                    r.action_mode,
                    r.policy,
                    r.episodes,
                    r.seed,
                    t0.elapsed().as_secs_f64()
                );
                println!("  success rate          {:>8.1} %", 100.0 * r.success_rate);
                println!(
                    "  final position error  {:>8.2} mm mean, {:.2} mm p95",
                    1e3 * r.pos_err_mean_m,
                    1e3 * r.pos_err_p95_m
                );
                println!(
                    "  final orientation err {:>8.2} deg mean, {:.2} deg p95",
                    r.ori_err_mean_rad.to_degrees(),
                    r.ori_err_p95_rad.to_degrees()
                );
                println!(
                    "  settling time         {:>8.2} s mean (settled episodes)",
                    r.settling_time_mean_s
                );
                println!("  control effort (RMS)  {:>8.3}", r.effort_rms_mean);
                println!("  chattering (TV/s)     {:>8.2}", r.chattering_mean);
                println!(
                    "  return                {:>8.2} mean, length {:.1} steps",
                    r.return_mean, r.length_mean
                );
                println!("  outcomes              {:?}", r.outcomes);
            }
            Ok(())
        }
        Command::Bench {
            json,
            seconds,
            sizes,
        } => {
            let report = bench::run(&sizes, seconds)?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&report)
                        .map_err(|e| Error::Parse(e.to_string()))?
                );
            } else {
                print!("{}", tables::bench(&report));
            }
            Ok(())
        }
        Command::Render {
            task,
            action_mode,
            seed,
            steps,
            width,
            height,
            out,
        } => {
            let cfg = env_config(&task, &action_mode, "{}")?;
            let mut b = Batch::new(cfg, 1, seed, AutoReset::Disabled, None)?;
            for _ in 0..steps {
                let a = b.reference_actions().to_vec();
                b.step(&a)?;
                if b.info(0).is_some_and(|i| i.done()) {
                    break;
                }
            }
            let env = b.env(0).ok_or_else(|| Error::Parse("no env".into()))?;
            let f = quadmanip_core::render::render(env, width, height)?;
            let mut bytes = format!("P6\n{} {}\n255\n", f.width, f.height).into_bytes();
            bytes.extend_from_slice(&f.data);
            std::fs::write(&out, bytes).map_err(|e| Error::Io {
                path: out.display().to_string(),
                reason: e.to_string(),
            })?;
            println!("wrote {}", out.display());
            Ok(())
        }
        Command::Gains {
            gains,
            gains_file,
            json,
        } => {
            let model = Model::qms();
            let (p, name) = preset(gains);
            let (g, name) = match gains_file {
                Some(f) => (DobGains::load(&f)?, "file"),
                None => (DobGains::preset(p), name),
            };
            let configs = ScenarioConfig::paper().visited_configurations(&model)?;
            let checks = eq33_check(&model, &g, &configs);
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&checks)
                        .map_err(|e| Error::Parse(e.to_string()))?
                );
            } else {
                println!(
                    "eq. (33) for the `{name}` gains on the qms plant, over the paper scenario's set points:"
                );
                print!("{}", tables::eq33(&checks));
            }
            Ok(())
        }
        Command::Paper {
            controller,
            gains,
            noise,
            seed,
            log_hz,
            gains_file,
            fmrlc_file,
            plant,
            out,
        } => {
            let plant = match plant {
                Some(p) => PlantConfig::load(p)?,
                None => PlantConfig::qms(),
            };
            let model = Arc::new(Model::new(plant)?);
            let mut cfg = ScenarioConfig::paper();
            cfg.noise = noise == OnOff::On;
            cfg.seed = seed;
            let physics_hz = 1.0 / cfg.dt;
            if !(log_hz.is_finite() && log_hz > 0.0 && log_hz <= physics_hz) {
                return Err(Error::InvalidInput {
                    name: "--log-hz".into(),
                    reason: format!("must be in (0, {physics_hz}], got {log_hz}"),
                });
            }
            let log_every = (physics_hz / log_hz).round().max(1.0) as u64;
            let (p, name) = preset(gains);
            let (gains, name) = match gains_file {
                Some(f) => (DobGains::load(&f)?, "file"),
                None => (DobGains::preset(p), name),
            };
            let result = match controller {
                Controller::Dob => run_dob(model, &cfg, gains, name, log_every)?,
                Controller::Fmrlc => {
                    let (fg, fname) = match fmrlc_file {
                        Some(f) => (FmrlcGains::load(&f)?, "file"),
                        None => (FmrlcGains::qms(), "qms"),
                    };
                    run_controller(
                        model,
                        &cfg,
                        ControllerKind::Fmrlc,
                        &gains,
                        &fg,
                        fname,
                        log_every,
                    )?
                }
            };
            std::fs::create_dir_all(&out).map_err(|e| Error::Io {
                path: out.display().to_string(),
                reason: e.to_string(),
            })?;
            write_trajectory_csv(&out.join("trajectory.csv"), &result.log)?;
            let json = serde_json::to_string_pretty(&result.summary)
                .map_err(|e| Error::Parse(e.to_string()))?;
            let sp = out.join("summary.json");
            std::fs::write(&sp, json).map_err(|e| Error::Io {
                path: sp.display().to_string(),
                reason: e.to_string(),
            })?;
            print!("{}", tables::scenario(&result.summary));
            println!(
                "wrote {} and {}",
                out.join("trajectory.csv").display(),
                sp.display()
            );
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("quadmanip: {e}");
            ExitCode::from(2)
        }
    }
}
