//! Every per-step output of a batch, declared once (EnvPool's habit): name, element type,
//! per-env shape, meaning, and how to read it from the batch. The Python binding returns all
//! of them from one call per step, the gRPC server converts them in one function, and both
//! clients build their infos from the same names.

use std::borrow::Cow;

use crate::batch::Batch;
use crate::env::{EnvSpec, EpisodeStats, N_REWARD_TERMS, Termination};

/// Element type of a column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    /// `float32`.
    F32,
    /// `float64`.
    F64,
    /// `bool`.
    Bool,
    /// `int8`.
    I8,
}

impl Dtype {
    /// The numpy / protocol name.
    pub fn name(self) -> &'static str {
        match self {
            Dtype::F32 => "float32",
            Dtype::F64 => "float64",
            Dtype::Bool => "bool",
            Dtype::I8 => "int8",
        }
    }
}

/// A column's values for the whole batch, row-major `[N × width]`.
#[derive(Debug, Clone, PartialEq)]
pub enum Values<'a> {
    /// `float32` values.
    F32(Cow<'a, [f32]>),
    /// `float64` values.
    F64(Cow<'a, [f64]>),
    /// Flags.
    Bool(Cow<'a, [bool]>),
    /// Codes.
    I8(Cow<'a, [i8]>),
}

impl Values<'_> {
    /// Owned values, to outlive the batch they were read from.
    pub fn into_owned(self) -> Values<'static> {
        match self {
            Values::F32(v) => Values::F32(Cow::Owned(v.into_owned())),
            Values::F64(v) => Values::F64(Cow::Owned(v.into_owned())),
            Values::Bool(v) => Values::Bool(Cow::Owned(v.into_owned())),
            Values::I8(v) => Values::I8(Cow::Owned(v.into_owned())),
        }
    }

    /// Appends `more` (of the same element type: one column of another batch).
    fn extend(&mut self, more: Values<'_>) {
        match (self, more) {
            (Values::F32(a), Values::F32(b)) => a.to_mut().extend_from_slice(&b),
            (Values::F64(a), Values::F64(b)) => a.to_mut().extend_from_slice(&b),
            (Values::Bool(a), Values::Bool(b)) => a.to_mut().extend_from_slice(&b),
            (Values::I8(a), Values::I8(b)) => a.to_mut().extend_from_slice(&b),
            // One column has one element type in every batch.
            _ => unreachable!("a step column changed its element type"),
        }
    }
}

/// Every column of [`STEP_COLUMNS`] over several batches of one configuration, their rows
/// stacked in the order of `parts` (what an asynchronous `recv` returns). Empty `parts` give
/// no columns.
pub fn gather(parts: &[&Batch]) -> Vec<(&'static StepColumn, Values<'static>)> {
    let Some((first, rest)) = parts.split_first() else {
        return Vec::new();
    };
    STEP_COLUMNS
        .iter()
        .map(|c| {
            let mut v = c.values(first).into_owned();
            for b in rest {
                v.extend(c.values(b));
            }
            (c, v)
        })
        .collect()
}

/// One per-step output column.
pub struct StepColumn {
    /// Name (the Python dict key, the protocol field).
    pub name: &'static str,
    /// Element type.
    pub dtype: Dtype,
    /// Meaning and unit.
    pub doc: &'static str,
    /// Values per env: `None` for a scalar, else the row width.
    width: fn(&EnvSpec) -> Option<usize>,
    values: for<'a> fn(&'a Batch) -> Values<'a>,
}

impl StepColumn {
    /// The column's shape for a batch of `n` envs: `[n]` or `[n, width]`.
    pub fn shape(&self, n: usize, spec: &EnvSpec) -> Vec<usize> {
        match (self.width)(spec) {
            None => vec![n],
            Some(w) => vec![n, w],
        }
    }

    /// The column's values in `batch` after its last step (or reset).
    pub fn values<'a>(&self, batch: &'a Batch) -> Values<'a> {
        (self.values)(batch)
    }
}

fn per_env<'a, T: Clone + 'a>(b: &'a Batch, f: impl Fn(usize) -> T) -> Cow<'a, [T]>
where
    [T]: ToOwned<Owned = Vec<T>>,
{
    Cow::Owned((0..b.len()).map(f).collect())
}

fn info(b: &Batch, i: usize) -> crate::env::StepInfo {
    b.info(i).copied().unwrap_or_default()
}

/// Every per-step output, in the order the bindings and the protocol list them.
pub const STEP_COLUMNS: [StepColumn; 14] = [
    StepColumn {
        name: "obs",
        dtype: Dtype::F32,
        doc: "observations (see the observation layout)",
        width: |s| Some(s.obs_dim),
        values: |b| Values::F32(Cow::Borrowed(b.observations())),
    },
    StepColumn {
        name: "rewards",
        dtype: Dtype::F64,
        doc: "reward of the step (the sum of reward_terms)",
        width: |_| None,
        values: |b| Values::F64(Cow::Borrowed(b.rewards())),
    },
    StepColumn {
        name: "terminated",
        dtype: Dtype::Bool,
        doc: "the episode ended (success or a failure; termination_codes says which)",
        width: |_| None,
        values: |b| Values::Bool(Cow::Borrowed(b.terminated())),
    },
    StepColumn {
        name: "truncated",
        dtype: Dtype::Bool,
        doc: "the episode reached its time limit",
        width: |_| None,
        values: |b| Values::Bool(Cow::Borrowed(b.truncated())),
    },
    StepColumn {
        name: "final_obs",
        dtype: Dtype::F32,
        doc: "same_step auto-reset: the last observation of an episode that ended (see has_final)",
        width: |s| Some(s.obs_dim),
        values: |b| Values::F32(Cow::Borrowed(b.final_observations())),
    },
    StepColumn {
        name: "has_final",
        dtype: Dtype::Bool,
        doc: "final_obs holds an ended episode's last observation",
        width: |_| None,
        values: |b| Values::Bool(per_env(b, |i| b.has_final(i))),
    },
    StepColumn {
        name: "was_reset",
        dtype: Dtype::Bool,
        doc: "next_step auto-reset: the env was reset at this step (action ignored)",
        width: |_| None,
        values: |b| Values::Bool(per_env(b, |i| b.was_reset(i))),
    },
    StepColumn {
        name: "reward_terms",
        dtype: Dtype::F64,
        doc: "the reward's terms, in the spec's reward_terms order",
        width: |_| Some(N_REWARD_TERMS),
        values: |b| Values::F64(Cow::Owned(b.reward_term_rows())),
    },
    StepColumn {
        name: "termination_codes",
        dtype: Dtype::I8,
        doc: "why the episode ended: -1 none, 0 success, 1 crash, 2 tilt, 3 out_of_bounds, 4 diverged, 5 dropped",
        width: |_| None,
        values: |b| Values::I8(per_env(b, |i| Termination::code_of(info(b, i).termination))),
    },
    StepColumn {
        name: "success",
        dtype: Dtype::Bool,
        doc: "the task has succeeded in this episode (its criterion, on the true state)",
        width: |_| None,
        values: |b| Values::Bool(per_env(b, |i| info(b, i).success)),
    },
    StepColumn {
        name: "pos_err",
        dtype: Dtype::F64,
        doc: "true end-effector position error to the current goal (m)",
        width: |_| None,
        values: |b| Values::F64(per_env(b, |i| info(b, i).pos_err)),
    },
    StepColumn {
        name: "ori_err",
        dtype: Dtype::F64,
        doc: "true end-effector orientation error to the current goal (rad)",
        width: |_| None,
        values: |b| Values::F64(per_env(b, |i| info(b, i).ori_err)),
    },
    StepColumn {
        name: "episode_stats",
        dtype: Dtype::F64,
        doc: "statistics of an episode that ended here (columns as EpisodeStats::FIELDS), NaN elsewhere",
        width: |_| Some(EpisodeStats::WIDTH),
        values: |b| Values::F64(Cow::Owned(b.episode_stat_rows())),
    },
    StepColumn {
        name: "reference_action",
        dtype: Dtype::F32,
        doc: "the analytic DOB reference's action for the current observation",
        width: |s| Some(s.act_dim),
        values: |b| Values::F32(Cow::Borrowed(b.reference_actions())),
    },
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::AutoReset;
    use crate::env::{ActionMode, EnvConfig};
    use crate::task::TaskKind;

    #[test]
    fn every_column_has_its_declared_type_and_shape() {
        let b = Batch::new(
            EnvConfig::new(TaskKind::PickPlace, ActionMode::Dob),
            3,
            0,
            AutoReset::SameStep,
            None,
        )
        .unwrap();
        let mut names: Vec<&str> = STEP_COLUMNS.iter().map(|c| c.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), STEP_COLUMNS.len(), "duplicate column names");
        for c in &STEP_COLUMNS {
            let want: usize = c.shape(3, b.spec()).iter().product();
            let (dtype, len) = match c.values(&b) {
                Values::F32(v) => (Dtype::F32, v.len()),
                Values::F64(v) => (Dtype::F64, v.len()),
                Values::Bool(v) => (Dtype::Bool, v.len()),
                Values::I8(v) => (Dtype::I8, v.len()),
            };
            assert_eq!((dtype, len), (c.dtype, want), "{}", c.name);
        }
    }
}
