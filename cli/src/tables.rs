//! The command line's tables (comfy-table, Markdown-style): the paper scenario's summary, the
//! eq. (33) gain check and the batch benchmark. The core returns data (all `Serialize`, also
//! printed by `--json`); how it reads on a terminal is decided here.

use comfy_table::{CellAlignment, Table, presets};
use quadmanip_core::bench::BenchReport;
use quadmanip_core::control::ChannelCheck;
use quadmanip_core::scenario::Summary;

/// A table with `header`, every column but the first right-aligned.
fn table(header: &[&str]) -> Table {
    let mut t = Table::new();
    t.load_preset(presets::ASCII_MARKDOWN)
        .set_header(header.to_vec());
    for c in t.column_iter_mut().skip(1) {
        c.set_cell_alignment(CellAlignment::Right);
    }
    t
}

fn yes_no(ok: bool) -> &'static str {
    if ok { "yes" } else { "NO" }
}

/// The paper scenario: per segment, per pick/release event, then the inputs and the cost.
pub fn scenario(s: &Summary) -> String {
    let mut t = table(&[
        "segment",
        "span (s)",
        "pos. error (mm)",
        "ori. error (°)",
        "settling (s)",
        "saturated rotor",
        "joint 1",
        "joint 2",
    ]);
    for g in &s.segments {
        t.add_row(vec![
            g.index.to_string(),
            format!("{:.0}–{:.0}", g.span[0], g.span[1]),
            format!("{:.2}", g.final_pos_err_m.map_or(f64::NAN, |v| v * 1e3)),
            format!(
                "{:.2}",
                g.final_ori_err_rad.map_or(f64::NAN, f64::to_degrees)
            ),
            g.settling_time_s
                .map_or("never".to_string(), |v| format!("{v:.2}")),
            g.saturation.rotor.to_string(),
            g.saturation.joint1.to_string(),
            g.saturation.joint2.to_string(),
        ]);
    }
    let mut e = table(&[
        "event",
        "at (s)",
        "peak deviation (mm)",
        "back within 1 cm after (s)",
    ]);
    for ev in &s.events {
        e.add_row(vec![
            ev.kind.clone(),
            format!("{:.1}", ev.time),
            format!("{:.2}", ev.peak_deviation_m * 1e3),
            ev.recovery_time_s
                .map_or("never".to_string(), |v| format!("{v:.2}")),
        ]);
    }
    let mut out = format!(
        "paper scenario: controller {} ({} gains), noise {}, seed {}\n{t}\n\n{e}\n",
        s.controller,
        s.gains,
        if s.noise { "on" } else { "off" },
        s.seed
    );
    out += &format!(
        "thrust range [{:.2}, {:.2}] N, max |joint torque| {:.3} N·m, controller call {:.0} ns (mean of {})\n",
        s.thrust_range_n[0],
        s.thrust_range_n[1],
        s.max_joint_torque_nm,
        s.mean_controller_ns,
        s.controller_calls
    );
    if let Some(d) = &s.diverged {
        out += &format!("DIVERGED: {d}\n");
    }
    out
}

/// Eq. (33) per channel: the bandwidth condition `ρ·g < g_v/2` and the robustness bound.
pub fn eq33(checks: &[ChannelCheck]) -> String {
    let mut t = table(&[
        "channel",
        "M_n",
        "M_ii range",
        "ρ range",
        "ρ·g",
        "g_v/2",
        "ok",
        "1/ρ",
        "bound",
        "ok",
    ]);
    for c in checks {
        t.add_row(vec![
            c.channel.clone(),
            format!("{:.4}", c.mn),
            format!("{:.5}–{:.5}", c.m_range[0], c.m_range[1]),
            format!("{:.2}–{:.2}", c.rho_range[0], c.rho_range[1]),
            format!("{:.2}", c.rho_g_max),
            format!("{:.1}", c.gv_half),
            yes_no(c.bandwidth_ok).to_string(),
            format!("{:.2}", c.inv_rho_max),
            format!("{:.2}", c.robustness_bound),
            yes_no(c.robustness_ok).to_string(),
        ]);
    }
    format!("{t}\n")
}

/// The batch benchmark with the 1 → 2 thread speed-up.
pub fn bench(r: &BenchReport) -> String {
    let mut t = table(&[
        "mode",
        "N",
        "env steps/s, 1 thread",
        "env steps/s, 2 threads",
        "physics steps/s, 2 threads",
        "2 / 1 threads",
    ]);
    for one in r.rows.iter().filter(|x| x.threads == 1) {
        let two = r.rows.iter().find(|x| {
            x.threads == 2 && x.num_envs == one.num_envs && x.action_mode == one.action_mode
        });
        let (e2, p2) = two.map_or((f64::NAN, f64::NAN), |t| {
            (t.env_steps_per_s, t.physics_steps_per_s)
        });
        t.add_row(vec![
            one.action_mode.clone(),
            one.num_envs.to_string(),
            format!("{:.0}", one.env_steps_per_s),
            format!("{e2:.0}"),
            format!("{p2:.0}"),
            format!("{:.2}×", e2 / one.env_steps_per_s),
        ]);
    }
    let resident = r.rss_bytes_per_env.map_or(String::new(), |v| {
        format!(", {v:.0} bytes resident per env (4096-env batch)")
    });
    format!(
        "{} batch step, {} physics steps per env step, {} cores (median of 5 blocks)\n{t}\nmemory: {} bytes per env (structs and buffers){resident}\n",
        r.task, r.substeps, r.cores, r.bytes_per_env
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_have_a_row_per_item_and_right_aligned_numbers() {
        let t = {
            let mut t = table(&["name", "value"]);
            t.add_row(vec!["a", "1.5"])
                .add_row(vec!["long name", "22.25"]);
            t.to_string()
        };
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 4, "{t}");
        assert!(lines[0].contains("name") && lines[0].contains("value"));
        // Right-aligned: the shorter number ends where the longer one does.
        let end = |l: &str, s: &str| l.find(s).map(|i| i + s.len());
        assert_eq!(end(lines[2], "1.5"), end(lines[3], "22.25"));
    }
}
