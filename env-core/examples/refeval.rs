//! Development helper: evaluate the reference policy with JSON config overrides.
#![allow(clippy::unwrap_used)]
use quadmanip_core::env::{ActionMode, EnvConfig};
use quadmanip_core::eval::evaluate_reference;
use quadmanip_core::task::TaskKind;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task: TaskKind = args[1].parse().unwrap();
    let mode: ActionMode = args[2].parse().unwrap();
    let n: usize = args[3].parse().unwrap();
    let ov: serde_json::Value =
        serde_json::from_str(args.get(4).map_or("{}", |s| s.as_str())).unwrap();
    let cfg = EnvConfig::with_overrides(task, mode, &ov).unwrap();
    let t = std::time::Instant::now();
    let r = evaluate_reference(cfg, n, 0, 64, None).unwrap();
    println!(
        "{} {:.1}mm {:.2}deg {:?}",
        r.success_rate,
        r.pos_err_mean_m * 1e3,
        r.ori_err_mean_rad.to_degrees(),
        r.outcomes
    );
    eprintln!("{:?}", t.elapsed());
}
