//! `quadmanip`: command-line runner of the QMS simulator.
//!
//! `quadmanip paper --controller dob [--gains paper|tuned] [--noise on|off] [--seed N]
//! [--log-hz H] [--plant FILE.toml] --out DIR` runs the paper's §5 scenario and writes
//! `DIR/trajectory.csv`, `DIR/summary.json` and a table on stdout.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use clap::{Parser, Subcommand, ValueEnum};
use quadmanip_core::control::{DobGains, GainPreset, eq33_check, eq33_table};
use quadmanip_core::scenario::{ScenarioConfig, run_dob, write_trajectory_csv};
use quadmanip_core::{Error, Model, PlantConfig};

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

fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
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
                print!("{}", eq33_table(&checks));
            }
            Ok(())
        }
        Command::Paper {
            controller: Controller::Dob,
            gains,
            noise,
            seed,
            log_hz,
            gains_file,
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
            let result = run_dob(model, &cfg, gains, name, log_every)?;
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
            print!("{}", result.summary.table());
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
