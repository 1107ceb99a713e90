//! The `quadmanip` binary: outputs of `paper`, and clear errors on bad arguments.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_quadmanip"))
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("quadmanip-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn paper_writes_trajectory_summary_and_table() {
    let out = tmpdir("paper");
    let o = bin()
        .args([
            "paper",
            "--controller",
            "dob",
            "--gains",
            "tuned",
            "--seed",
            "4",
            "--log-hz",
            "10",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("pick") && stdout.contains("release"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..8], &["t", "X", "Y", "Z", "qw", "qx", "qy", "qz"]);
    assert_eq!(lines.count(), 700);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["segments"].as_array().unwrap().len(), 4);
    assert!(summary["mean_controller_ns"].as_f64().unwrap() > 0.0);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_arguments_fail_with_a_message() {
    let out = tmpdir("bad");
    let o = bin()
        .args(["paper", "--log-hz", "0", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--log-hz"));
    let o = bin()
        .args(["paper", "--gains", "fast", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("fast"));
    let o = bin()
        .args(["paper", "--plant", "/nonexistent.toml", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent.toml"));
}

#[test]
fn invalid_plant_file_names_the_field() {
    let dir = tmpdir("plant");
    std::fs::create_dir_all(&dir).unwrap();
    let mut cfg = quadmanip_core::PlantConfig::qms();
    cfg.link1.mass = -1.0;
    let f = dir.join("plant.toml");
    std::fs::write(&f, toml::to_string(&cfg).unwrap()).unwrap();
    let o = bin()
        .args(["paper", "--plant"])
        .arg(&f)
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("link1.mass"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn gains_reports_eq33() {
    let o = bin()
        .args(["gains", "--gains", "paper", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let j2 = v
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["channel"] == "theta2")
        .unwrap();
    assert_eq!(j2["bandwidth_ok"], false);
}

#[test]
fn fmrlc_runs_in_paper_and_eval_and_its_errors_are_named() {
    let out = tmpdir("fmrlc");
    let o = bin()
        .args(["paper", "--controller", "fmrlc", "--log-hz", "10", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["controller"], "fmrlc");
    assert!(summary["diverged"].is_null());
    let o = bin()
        .args([
            "eval",
            "--task",
            "Reach-v1",
            "--policy",
            "fmrlc",
            "--episodes",
            "4",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["policy"], "fmrlc");
    assert_eq!(r["action_mode"], "setpoint");
    for (args, needle) in [
        (
            vec!["eval", "--task", "Reach-v1", "--policy", "pid"],
            "--policy",
        ),
        (
            vec![
                "eval",
                "--task",
                "Reach-v1",
                "--policy",
                "fmrlc",
                "--action-mode",
                "dob",
            ],
            "--action-mode",
        ),
        (vec!["eval", "--task", "Fly-v0"], "Fly-v0"),
    ] {
        let o = bin().args(&args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    // A FMRLC file with a bad field is named.
    let f = out.join("bad.toml");
    let mut g = quadmanip_core::control::FmrlcGains::qms();
    g.sets = 4;
    std::fs::write(&f, toml::to_string(&g).unwrap()).unwrap();
    let o = bin()
        .args(["paper", "--controller", "fmrlc", "--fmrlc-file"])
        .arg(&f)
        .arg("--out")
        .arg(out.join("o"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("fmrlc.sets"));
    let _ = std::fs::remove_dir_all(&out);
}
