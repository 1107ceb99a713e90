//! Python bindings of quadmanip (`quadmanip._native`). Thin: they convert, validate and
//! delegate to `quadmanip-core`; no physics or task logic lives here.
//!
//! - `VecEnv`: a [`Batch`] of environments. Stepping copies the actions out of NumPy, then
//!   releases the GIL (`py.detach`) while the Rust-owned buffers are stepped on rayon, and
//!   copies the results into new arrays.
//! - `AsyncVecEnv`: an [`AsyncBatch`] (EnvPool's `send`/`recv`), stepped on Rust worker
//!   threads while Python holds no lock.
//! - `Model`: FK/IK, mass matrix and bias forces (paper and free-flyer coordinates), forward
//!   dynamics, RK4 rollouts and the URDF, for analysis and validation.
//!
//! Errors map to the exception tree of `quadmanip.errors` (configuration and input errors are
//! also `ValueError`s). A panic (a bug) is caught at this boundary and raised as
//! `quadmanip.errors.QuadmanipError`; none reaches Python as a `PanicException`.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Once};

use nalgebra::{Matrix3, Vector3};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyType};
use quadmanip_core::asynchronous::AsyncBatch;
use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::dynamics::{self, GenVec, Inputs, State, Wrench};
use quadmanip_core::env::{ActionMode, EnvConfig, EpisodeStats, Termination};
use quadmanip_core::eval::summary;
use quadmanip_core::kinematics::{IkOptions, Pose, fk, ik};
use quadmanip_core::output::{STEP_COLUMNS, Values};
use quadmanip_core::task::TaskKind;
use quadmanip_core::{Error, Model, PlantConfig};

/// What `__reduce__` returns: the constructor and its arguments (state bytes, threads).
type Reduced<'py> = (Bound<'py, PyAny>, (Bound<'py, PyBytes>, Option<usize>));

/// Converts a core error into the matching `quadmanip.errors` exception, with `.field` set
/// to the field or argument it names (as a server's error details set it).
fn py_err(e: Error) -> PyErr {
    let (name, field) = match &e {
        Error::InvalidConfig { field, .. } => ("ConfigError", Some(field.clone())),
        Error::Parse(_) => ("ConfigError", None),
        Error::InvalidInput { name, .. } => ("InvalidInputError", Some(name.clone())),
        Error::Unreachable(_) => ("UnreachableError", None),
        Error::Diverged(_) => ("SimulationError", None),
        Error::Io { .. } => ("QuadmanipIOError", None),
    };
    Python::attach(|py| {
        let made = py
            .import("quadmanip.errors")
            .and_then(|m| m.getattr(name))
            .and_then(|cls| cls.call1((e.to_string(),)));
        match made {
            Ok(err) => {
                if let Some(f) = field {
                    let _ = err.setattr("field", f);
                }
                PyErr::from_value(err)
            }
            Err(_) => PyValueError::new_err(e.to_string()),
        }
    })
}

fn input_err(name: &str, reason: impl Into<String>) -> PyErr {
    py_err(Error::InvalidInput {
        name: name.into(),
        reason: reason.into(),
    })
}

/// The configuration of `task` in `action_mode` with the overrides of `config_json`.
fn config_of(task: &str, action_mode: &str, config_json: &str) -> PyResult<EnvConfig> {
    let task: TaskKind = task.parse().map_err(py_err)?;
    let mode: ActionMode = action_mode.parse().map_err(py_err)?;
    let ov: serde_json::Value = serde_json::from_str(config_json)
        .map_err(|e| py_err(Error::Parse(format!("config is not valid JSON: {e}"))))?;
    EnvConfig::with_overrides(task, mode, &ov).map_err(py_err)
}

/// Runs `f`, turning a panic (a bug) into `QuadmanipError`.
fn guarded<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            Python::attach(|py| {
                let cls = py
                    .import("quadmanip.errors")
                    .and_then(|m| m.getattr("QuadmanipError"))
                    .and_then(|c| c.cast_into::<PyType>().map_err(PyErr::from));
                Err(match cls {
                    Ok(t) => PyErr::from_type(t, format!("internal error (please report): {msg}")),
                    Err(e) => e,
                })
            })
        }
    }
}

fn vec1<'py, T: numpy::Element>(py: Python<'py>, v: Vec<T>) -> Bound<'py, PyArray1<T>> {
    Array1::from_vec(v).into_pyarray(py)
}

fn mat2<'py, T: numpy::Element>(
    py: Python<'py>,
    v: Vec<T>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<T>>> {
    Array2::from_shape_vec((rows, cols), v)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Sets `d[name]` to `v` as a numpy array of `shape` (`[n]` or `[n, w]`).
fn put_column(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    name: &str,
    shape: &[usize],
    v: Values<'_>,
) -> PyResult<()> {
    fn array<'py, T: numpy::Element + Clone>(
        py: Python<'py>,
        v: std::borrow::Cow<'_, [T]>,
        shape: &[usize],
    ) -> PyResult<Bound<'py, PyAny>> {
        let v = v.into_owned();
        Ok(match *shape {
            [_] => Array1::from_vec(v).into_pyarray(py).into_any(),
            [n, w] => Array2::from_shape_vec((n, w), v)
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .into_pyarray(py)
                .into_any(),
            _ => return Err(PyValueError::new_err("a step column is 1-D or 2-D")),
        })
    }
    let a = match v {
        Values::F32(v) => array(py, v, shape)?,
        Values::F64(v) => array(py, v, shape)?,
        Values::Bool(v) => array(py, v, shape)?,
        Values::I8(v) => array(py, v, shape)?,
    };
    d.set_item(name, a)
}

/// Every column of [`STEP_COLUMNS`] of `batch` as a dict of numpy arrays.
fn outputs<'py>(py: Python<'py>, batch: &Batch) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for c in &STEP_COLUMNS {
        put_column(
            py,
            &d,
            c.name,
            &c.shape(batch.len(), batch.spec()),
            c.values(batch),
        )?;
    }
    Ok(d)
}

/// A batch of QMS environments stepped in Rust.
#[pyclass(module = "quadmanip._native", name = "VecEnv")]
struct PyVecEnv {
    batch: Batch,
}

#[pymethods]
impl PyVecEnv {
    #[new]
    #[pyo3(signature = (task, action_mode = "dob", num_envs = 1, seed = 0, autoreset = "next_step", config_json = "{}", threads = None))]
    fn new(
        task: &str,
        action_mode: &str,
        num_envs: usize,
        seed: u64,
        autoreset: &str,
        config_json: &str,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        guarded(|| {
            let ar: AutoReset = autoreset.parse().map_err(py_err)?;
            let cfg = config_of(task, action_mode, config_json)?;
            let pool = threads
                .map(Batch::thread_pool)
                .transpose()
                .map_err(py_err)?;
            let batch = Batch::new(cfg, num_envs, seed, ar, pool).map_err(py_err)?;
            Ok(Self { batch })
        })
    }

    /// Number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.len()
    }
    /// Threads of this batch's own pool (None: the global pool).
    #[getter]
    fn threads(&self) -> Option<usize> {
        self.batch.threads()
    }
    /// Observation length.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.batch.spec().obs_dim
    }
    /// Action length.
    #[getter]
    fn act_dim(&self) -> usize {
        self.batch.spec().act_dim
    }
    /// Auto-reset mode name.
    #[getter]
    fn autoreset(&self) -> &'static str {
        self.batch.autoreset().name()
    }
    /// The spaces as JSON.
    fn spec_json(&self) -> PyResult<String> {
        serde_json::to_string(self.batch.spec()).map_err(|e| PyValueError::new_err(e.to_string()))
    }
    /// The full configuration as JSON.
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(self.batch.config()).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Resets (all, or where `mask` is true); returns the observations.
    #[pyo3(signature = (seed = None, mask = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        guarded(|| {
            let n = self.batch.len();
            let mask: Vec<bool> = match mask {
                Some(m) => m
                    .as_slice()
                    .map_err(|e| input_err("mask", e.to_string()))?
                    .to_vec(),
                None => vec![true; n],
            };
            let batch = &mut self.batch;
            py.detach(|| batch.reset_masked(&mask, seed))
                .map_err(py_err)?;
            outputs(py, &self.batch)
        })
    }

    /// Steps with `actions` (float32, shape (num_envs, act_dim)) and returns every per-step
    /// output as a dict of arrays (`step_columns()`: one call per step).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyDict>> {
        guarded(|| {
            let (n, ad) = (self.batch.len(), self.batch.spec().act_dim);
            let shape = actions.shape();
            if shape != [n, ad] {
                return Err(input_err(
                    "actions",
                    format!("expected shape ({n}, {ad}), got {shape:?}"),
                ));
            }
            let batch = &mut self.batch;
            match actions.as_slice() {
                Ok(a) => py.detach(|| batch.step(a)),
                Err(_) => {
                    let owned: Vec<f32> = actions.as_array().iter().copied().collect();
                    py.detach(|| batch.step(&owned))
                }
            }
            .map_err(py_err)?;
            outputs(py, &self.batch)
        })
    }

    /// The whole batch as bytes (`Batch::state`: configuration, every env's state, the
    /// auto-reset bookkeeping, the last outputs); `set_state` or `from_state` continue from
    /// it bit for bit. Pickling and copying go through it.
    fn get_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        let batch = &self.batch;
        let state = py.detach(|| batch.state());
        PyBytes::new(py, &state)
    }

    /// Continues from `get_state()` of a batch with the same configuration and size.
    fn set_state(&mut self, py: Python<'_>, state: &[u8]) -> PyResult<()> {
        guarded(|| {
            let batch = &mut self.batch;
            py.detach(|| batch.set_state(state)).map_err(py_err)
        })
    }

    /// A batch continuing from `get_state()`, on its own pool of `threads` threads.
    #[staticmethod]
    #[pyo3(signature = (state, threads = None))]
    fn from_state(py: Python<'_>, state: &[u8], threads: Option<usize>) -> PyResult<Self> {
        guarded(|| {
            let pool = threads
                .map(Batch::thread_pool)
                .transpose()
                .map_err(py_err)?;
            let batch = py
                .detach(|| Batch::from_state(state, pool))
                .map_err(py_err)?;
            Ok(Self { batch })
        })
    }

    /// Pickling (and `copy`/`deepcopy`): rebuilt by `from_state` from `get_state()`.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduced<'py>> {
        let py = slf.py();
        let this = slf.borrow();
        let from_state = slf.get_type().getattr("from_state")?;
        Ok((from_state, (this.get_state(py), this.batch.threads())))
    }

    /// Every per-step output of the last step (or reset), as `step` returns them.
    fn outputs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        outputs(py, &self.batch)
    }

    /// Current observations (num_envs, obs_dim).
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        mat2(
            py,
            self.batch.observations().to_vec(),
            self.batch.len(),
            self.batch.spec().obs_dim,
        )
    }
    /// The reference policy's actions for the current observations (num_envs, act_dim).
    fn reference_actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        mat2(
            py,
            self.batch.reference_actions().to_vec(),
            self.batch.len(),
            self.batch.spec().act_dim,
        )
    }
    /// An RGB frame (height, width, 3) of env `index`.
    #[pyo3(signature = (index = 0, width = 480, height = 360))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        width: usize,
        height: usize,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        guarded(|| {
            let env = self.batch.env(index).ok_or_else(|| {
                input_err(
                    "index",
                    format!("no env {index} in a batch of {}", self.batch.len()),
                )
            })?;
            let f = quadmanip_core::render::render(env, width, height).map_err(py_err)?;
            Array3::from_shape_vec((f.height, f.width, 3), f.data)
                .map(|a| a.into_pyarray(py))
                .map_err(|e| PyValueError::new_err(e.to_string()))
        })
    }
    /// Steps `steps` times with the reference actions entirely in Rust (benchmarks compare
    /// this with stepping from Python).
    fn step_reference_n(&mut self, py: Python<'_>, steps: usize) -> PyResult<()> {
        guarded(|| {
            let batch = &mut self.batch;
            py.detach(|| {
                let mut a = vec![0.0f32; batch.reference_actions().len()];
                for _ in 0..steps {
                    a.copy_from_slice(batch.reference_actions());
                    batch.step(&a)?;
                }
                Ok(())
            })
            .map_err(py_err)
        })
    }
    /// What the analytic reference policy's work costs per agent step in env `index`'s
    /// action mode, measured in Rust on copies of the env (median of 5 blocks of `calls`
    /// calls, one thread), as JSON: `decision_ns` (the control-rate decision), `inner_call_ns`
    /// (one physics-rate controller call), `inner_calls` (per agent step).
    #[pyo3(signature = (index = 0, calls = 2000))]
    fn reference_cost_json(&self, py: Python<'_>, index: usize, calls: usize) -> PyResult<String> {
        guarded(|| {
            let env = self
                .batch
                .env(index)
                .ok_or_else(|| input_err("index", format!("no env {index}")))?;
            let c = py.detach(|| env.reference_cost(calls.clamp(1, 1_000_000)));
            serde_json::to_string(&c).map_err(|e| PyValueError::new_err(e.to_string()))
        })
    }
    /// Per-segment (position, orientation) mean final errors of `Track-v1` for env `index`.
    fn track_final_errors(&self, index: usize) -> PyResult<Vec<(f64, f64)>> {
        self.batch
            .env(index)
            .map(|e| e.track_final_errors())
            .ok_or_else(|| input_err("index", format!("no env {index}")))
    }
}

fn arr_fixed<const N: usize>(a: &PyReadonlyArray1<'_, f64>, name: &str) -> PyResult<[f64; N]> {
    let v: Vec<f64> = a.as_array().iter().copied().collect();
    if v.len() != N {
        return Err(input_err(
            name,
            format!("expected {N} values, got {}", v.len()),
        ));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(input_err(name, "contains a non-finite value"));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(&v);
    Ok(out)
}

fn gen_to_py<'py>(py: Python<'py>, g: &GenVec) -> Bound<'py, PyArray1<f64>> {
    vec1(py, g.iter().copied().collect())
}

fn mm_to_py<'py>(py: Python<'py>, m: &dynamics::MassMatrix) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let mut v = Vec::with_capacity(64);
    for r in 0..8 {
        for c in 0..8 {
            v.push(m[(r, c)]);
        }
    }
    mat2(py, v, 8, 8)
}

fn inputs_of(u: [f64; 6]) -> Inputs {
    Inputs {
        rotor: [u[0], u[1], u[2], u[3]],
        joint: [u[4], u[5]],
    }
}

fn check_payload(p: f64) -> PyResult<f64> {
    if p.is_finite() && p >= 0.0 {
        Ok(p)
    } else {
        Err(input_err(
            "payload_kg",
            format!("must be finite and >= 0, got {p}"),
        ))
    }
}

/// The plant: kinematics and dynamics for analysis and validation.
/// EnvPool-style asynchronous envs ([`AsyncBatch`]): `send` actions for some envs, `recv`
/// the `batch_size` that finished first. Both release the GIL; `recv` blocks in Rust.
#[pyclass(module = "quadmanip._native", name = "AsyncVecEnv", frozen)]
struct PyAsyncVecEnv {
    inner: AsyncBatch,
}

#[pymethods]
impl PyAsyncVecEnv {
    #[new]
    #[pyo3(signature = (task, action_mode = "dob", num_envs = 1, batch_size = None, seed = 0, config_json = "{}", threads = None, mixed = Vec::new()))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        task: &str,
        action_mode: &str,
        num_envs: usize,
        batch_size: Option<usize>,
        seed: u64,
        config_json: &str,
        threads: Option<usize>,
        mixed: Vec<(usize, String)>,
    ) -> PyResult<Self> {
        guarded(|| {
            let mut parts = vec![(config_of(task, action_mode, config_json)?, num_envs)];
            for (n, json) in &mixed {
                parts.push((config_of(task, action_mode, json)?, *n));
            }
            let total: usize = parts.iter().map(|(_, n)| n).sum();
            let threads = threads.unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
            });
            let inner = AsyncBatch::mixed(parts, batch_size.unwrap_or(total), seed, threads)
                .map_err(py_err)?;
            Ok(Self { inner })
        })
    }
    /// Number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.len()
    }
    /// Envs per `recv`.
    #[getter]
    fn batch_size(&self) -> usize {
        self.inner.batch_size()
    }
    /// Worker threads.
    #[getter]
    fn threads(&self) -> usize {
        self.inner.threads()
    }
    /// The spaces as JSON.
    fn spec_json(&self) -> PyResult<String> {
        serde_json::to_string(self.inner.spec()).map_err(|e| PyValueError::new_err(e.to_string()))
    }
    /// The full configuration as JSON.
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(self.inner.config()).map_err(|e| PyValueError::new_err(e.to_string()))
    }
    /// Resets every env; their outputs arrive through `recv`.
    #[pyo3(signature = (seed = None))]
    fn async_reset(&self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        guarded(|| {
            let inner = &self.inner;
            py.detach(|| inner.async_reset(seed)).map_err(py_err)
        })
    }
    /// Queues a step for each of `env_id` (int64, shape (k,)) with its row of `actions`
    /// (float32, shape (k, act_dim)).
    fn send(
        &self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
        env_id: PyReadonlyArray1<'_, i64>,
    ) -> PyResult<()> {
        guarded(|| {
            let ad = self.inner.spec().act_dim;
            let k = env_id.len();
            if actions.shape() != [k, ad] {
                return Err(input_err(
                    "actions",
                    format!(
                        "expected shape ({k}, {ad}) for {k} env ids, got {:?}",
                        actions.shape()
                    ),
                ));
            }
            let ids = env_id
                .as_array()
                .iter()
                .map(|&i| {
                    usize::try_from(i)
                        .map_err(|_| input_err("env_id", format!("{i} is not an env")))
                })
                .collect::<PyResult<Vec<usize>>>()?;
            let a: Vec<f32> = actions.as_array().iter().copied().collect();
            let inner = &self.inner;
            py.detach(|| inner.send(&ids, &a)).map_err(py_err)
        })
    }
    /// Waits for the `batch_size` envs that finish first: every per-step output of theirs
    /// (`step_columns()`, rows in the order they finished) and `env_id`.
    fn recv<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guarded(|| {
            let inner = &self.inner;
            let r = py.detach(|| inner.recv()).map_err(py_err)?;
            let d = PyDict::new(py);
            let bs = r.env_ids.len();
            for (c, v) in r.columns {
                put_column(py, &d, c.name, &c.shape(bs, self.inner.spec()), v)?;
            }
            let ids: Vec<i64> = r.env_ids.iter().map(|&i| i as i64).collect();
            d.set_item("env_id", vec1(py, ids))?;
            Ok(d)
        })
    }
}

#[pyclass(module = "quadmanip._native", name = "Model", frozen)]
struct PyModel {
    model: Arc<Model>,
}

#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (preset = "qms", config_toml = None))]
    fn new(preset: &str, config_toml: Option<&str>) -> PyResult<Self> {
        let cfg = match config_toml {
            Some(t) => PlantConfig::from_toml_str(t).map_err(py_err)?,
            None => PlantConfig::preset(preset).map_err(py_err)?,
        };
        Ok(Self {
            model: Arc::new(Model::new(cfg).map_err(py_err)?),
        })
    }
    /// The plant configuration as TOML.
    fn config_toml(&self) -> PyResult<String> {
        self.model.config.to_toml_string().map_err(py_err)
    }
    /// The plant configuration as JSON.
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.model.config).map_err(|e| PyValueError::new_err(e.to_string()))
    }
    /// URDF of the plant with `payload_kg` at the end-effector.
    #[pyo3(signature = (payload_kg = 0.0))]
    fn urdf(&self, payload_kg: f64) -> PyResult<String> {
        Ok(self.model.urdf(check_payload(payload_kg)?))
    }
    /// End-effector pose (4, 4) for paper coordinates q = [X, Y, Z, φ, θ, ψ, θ1, θ2].
    fn fk<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = arr_fixed::<8>(&q, "q")?;
        let t = fk(&self.model, &q).to_homogeneous();
        mat2(py, t.iter().flatten().copied().collect(), 4, 4)
    }
    /// ζ = [X, Y, Z, ψ, θ1, θ2] putting the end-effector at the (4, 4) pose `T` (eqs. 6–13);
    /// `psi` is the preferred yaw in the degenerate cases.
    #[pyo3(signature = (t, psi = None))]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        t: PyReadonlyArray2<'py, f64>,
        psi: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        if t.shape() != [4, 4] {
            return Err(input_err(
                "T",
                format!("expected shape (4, 4), got {:?}", t.shape()),
            ));
        }
        let a = t.as_array();
        let pose = Pose {
            rot: Matrix3::from_fn(|r, c| a[[r, c]]),
            pos: Vector3::new(a[[0, 3]], a[[1, 3]], a[[2, 3]]),
        };
        let (z, _) = ik(
            &self.model,
            &pose,
            IkOptions {
                psi,
                upper_branch: false,
            },
        )
        .map_err(py_err)?;
        Ok(vec1(py, z.to_vec()))
    }
    /// M(q) of eq. (14) in paper coordinates (8, 8).
    #[pyo3(signature = (q, payload_kg = 0.0))]
    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray1<'py, f64>,
        payload_kg: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = arr_fixed::<8>(&q, "q")?;
        mm_to_py(
            py,
            &dynamics::mass_matrix_paper(&self.model, check_payload(payload_kg)?, &q),
        )
    }
    /// C(q, q̇)q̇ + G(q) of eq. (14) in paper coordinates (8,).
    #[pyo3(signature = (q, qdot, payload_kg = 0.0))]
    fn bias_forces<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray1<'py, f64>,
        qdot: PyReadonlyArray1<'py, f64>,
        payload_kg: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = arr_fixed::<8>(&q, "q")?;
        let qd = arr_fixed::<8>(&qdot, "qdot")?;
        Ok(gen_to_py(
            py,
            &dynamics::bias_forces_paper(&self.model, check_payload(payload_kg)?, &q, &qd),
        ))
    }
    /// Mass matrix in free-flyer coordinates ν = [v_body, ω_body, θ̇1, θ̇2] (Pinocchio's) at a
    /// 17-state.
    #[pyo3(signature = (state, payload_kg = 0.0))]
    fn free_flyer_mass_matrix<'py>(
        &self,
        py: Python<'py>,
        state: PyReadonlyArray1<'py, f64>,
        payload_kg: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let x = State::from_slice(&arr_fixed::<17>(&state, "state")?).map_err(py_err)?;
        mm_to_py(
            py,
            &dynamics::crba(&self.model, check_payload(payload_kg)?, x.theta()),
        )
    }
    /// Bias h(q, ν) (Pinocchio's `nle`) in free-flyer coordinates at a 17-state.
    #[pyo3(signature = (state, payload_kg = 0.0))]
    fn free_flyer_bias<'py>(
        &self,
        py: Python<'py>,
        state: PyReadonlyArray1<'py, f64>,
        payload_kg: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = State::from_slice(&arr_fixed::<17>(&state, "state")?).map_err(py_err)?;
        let h = dynamics::rnea(
            &self.model,
            check_payload(payload_kg)?,
            &x.rot_world_body(),
            x.theta(),
            &x.nu(),
            &GenVec::zeros(),
            true,
        );
        Ok(gen_to_py(py, &h))
    }
    /// Generalised force τ_ν of inputs [F1, F2, F3, F4, τ1, τ2] (saturated) at a 17-state.
    fn input_forces<'py>(
        &self,
        py: Python<'py>,
        state: PyReadonlyArray1<'py, f64>,
        inputs: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = State::from_slice(&arr_fixed::<17>(&state, "state")?).map_err(py_err)?;
        let u = inputs_of(arr_fixed::<6>(&inputs, "inputs")?).saturated(&self.model);
        let tau = dynamics::generalized_force(
            &self.model,
            &x.rot_world_body(),
            x.theta(),
            x.theta_dot(),
            &u,
            &Wrench::default(),
        );
        Ok(gen_to_py(py, &tau))
    }
    /// ν̇ (free-flyer coordinates) under inputs at a 17-state.
    #[pyo3(signature = (state, inputs, payload_kg = 0.0))]
    fn forward_dynamics<'py>(
        &self,
        py: Python<'py>,
        state: PyReadonlyArray1<'py, f64>,
        inputs: PyReadonlyArray1<'py, f64>,
        payload_kg: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = State::from_slice(&arr_fixed::<17>(&state, "state")?).map_err(py_err)?;
        let u = inputs_of(arr_fixed::<6>(&inputs, "inputs")?).saturated(&self.model);
        let d = dynamics::state_derivative(
            &self.model,
            check_payload(payload_kg)?,
            &x,
            &u,
            &Wrench::default(),
            true,
        )
        .ok_or_else(|| py_err(Error::Diverged("singular mass matrix".into())))?;
        Ok(gen_to_py(py, &d.nu_dot))
    }
    /// RK4 rollout: states (T+1, 17) from `state0` (17,) under `inputs` (T, 6), zero-order
    /// hold, step `dt`.
    #[pyo3(signature = (state0, inputs, dt = 0.001, payload_kg = 0.0))]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        state0: PyReadonlyArray1<'py, f64>,
        inputs: PyReadonlyArray2<'py, f64>,
        dt: f64,
        payload_kg: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        guarded(|| {
            let x0 = State::from_slice(&arr_fixed::<17>(&state0, "state0")?).map_err(py_err)?;
            let shape = inputs.shape();
            if shape.len() != 2 || shape[1] != 6 {
                return Err(input_err(
                    "inputs",
                    format!("expected shape (T, 6), got {shape:?}"),
                ));
            }
            if !(dt.is_finite() && dt > 0.0 && dt <= 0.05) {
                return Err(input_err("dt", format!("must be in (0, 0.05], got {dt}")));
            }
            let payload = check_payload(payload_kg)?;
            let owned;
            let u: &[f64] = match inputs.as_slice() {
                Ok(u) => u,
                Err(_) => {
                    owned = inputs.as_array().iter().copied().collect::<Vec<f64>>();
                    &owned
                }
            };
            // The states are written straight into the (fresh, C-contiguous) result array.
            let result = PyArray2::<f64>::zeros(py, [shape[0] + 1, 17], false);
            let mut rw = result.readwrite();
            let out = rw
                .as_slice_mut()
                .map_err(|e| input_err("rollout", e.to_string()))?;
            let model = &self.model;
            py.detach(|| dynamics::rollout(model, payload, &x0, u, dt, out))
                .map_err(py_err)?;
            drop(rw);
            Ok(result)
        })
    }
    /// RK4 rollouts of B trajectories at once: states (B, T+1, 17) from `states0` (B, 17)
    /// under `inputs` (B, T, 6), stepped several per instruction (`dynamics::group`), each
    /// bit for bit its own `rollout`.
    #[pyo3(signature = (states0, inputs, dt = 0.001, payload_kg = 0.0))]
    fn rollout_batch<'py>(
        &self,
        py: Python<'py>,
        states0: PyReadonlyArray2<'py, f64>,
        inputs: PyReadonlyArray3<'py, f64>,
        dt: f64,
        payload_kg: f64,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        guarded(|| {
            let (s0, shape) = (states0.shape(), inputs.shape());
            if s0[1] != 17 {
                return Err(input_err(
                    "states0",
                    format!("expected shape (B, 17), got {s0:?}"),
                ));
            }
            if shape[0] != s0[0] || shape[2] != 6 {
                return Err(input_err(
                    "inputs",
                    format!("expected shape ({}, T, 6), got {shape:?}", s0[0]),
                ));
            }
            if !(dt.is_finite() && dt > 0.0 && dt <= 0.05) {
                return Err(input_err("dt", format!("must be in (0, 0.05], got {dt}")));
            }
            let payload = check_payload(payload_kg)?;
            let x0 = states0
                .as_array()
                .rows()
                .into_iter()
                .enumerate()
                .map(|(b, r)| {
                    State::from_slice(&r.to_vec())
                        .map_err(|e| input_err(&format!("states0[{b}]"), e.to_string()))
                })
                .collect::<PyResult<Vec<State>>>()?;
            let u: Vec<f64> = inputs.as_array().iter().copied().collect();
            let result = PyArray3::<f64>::zeros(py, [shape[0], shape[1] + 1, 17], false);
            let mut rw = result.readwrite();
            let out = rw
                .as_slice_mut()
                .map_err(|e| input_err("rollout_batch", e.to_string()))?;
            let model = &self.model;
            py.detach(|| dynamics::group::rollout_batch(model, payload, &x0, &u, dt, out))
                .map_err(py_err)?;
            drop(rw);
            Ok(result)
        })
    }
}

/// Task ids known to the core.
#[pyfunction]
fn task_ids() -> Vec<&'static str> {
    TaskKind::ALL.iter().map(|t| t.id()).collect()
}

/// The observation entries before the previous action: `(name, meaning and unit)`.
#[pyfunction]
fn observation_layout() -> Vec<(&'static str, &'static str)> {
    quadmanip_core::env::OBS_LAYOUT
        .iter()
        .map(|e| (e.name, e.doc))
        .collect()
}

/// The per-step outputs `VecEnv.step` returns: `(name, dtype, meaning)`.
#[pyfunction]
fn step_columns() -> Vec<(&'static str, &'static str, &'static str)> {
    STEP_COLUMNS
        .iter()
        .map(|c| (c.name, c.dtype.name(), c.doc))
        .collect()
}

/// Names of the columns of the `episode_stats` output.
#[pyfunction]
fn episode_fields() -> Vec<&'static str> {
    EpisodeStats::FIELDS.to_vec()
}

/// Termination reasons by wire code (`termination` column: code i is entry i, −1 none).
#[pyfunction]
fn termination_reasons() -> Vec<&'static str> {
    Termination::ALL.iter().map(|t| t.name()).collect()
}

/// Action modes known to the core.
#[pyfunction]
fn action_modes() -> Vec<&'static str> {
    ActionMode::ALL.iter().map(|m| m.name()).collect()
}

/// The default configuration of a task and mode, as JSON.
#[pyfunction]
fn default_config_json(task: &str, action_mode: &str) -> PyResult<String> {
    let task: TaskKind = task.parse().map_err(py_err)?;
    let mode: ActionMode = action_mode.parse().map_err(py_err)?;
    serde_json::to_string(&EnvConfig::new(task, mode))
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

/// `(summary JSON, log, column names)` of [`paper_scenario`].
type ScenarioOutput<'py> = (String, Bound<'py, PyArray2<f64>>, Vec<&'static str>);

/// The paper's §5 scenario (the `Track-v1` schedule: 70 s, 150 g picked at 15 s and released
/// at 55 s) with the `dob` or `fmrlc` controller at 1 kHz. Returns the summary as JSON, the
/// log (rows every `1000/log_hz` physics steps) and its column names.
#[pyfunction]
#[pyo3(signature = (controller = "dob", noise = true, seed = 0, log_hz = 100.0, gains = "tuned"))]
fn paper_scenario<'py>(
    py: Python<'py>,
    controller: &str,
    noise: bool,
    seed: u64,
    log_hz: f64,
    gains: &str,
) -> PyResult<ScenarioOutput<'py>> {
    use quadmanip_core::control::{ControllerKind, DobGains, FmrlcGains, GainPreset};
    use quadmanip_core::scenario::{ScenarioConfig, TRAJECTORY_COLUMNS, run_controller};
    guarded(|| {
        let kind: ControllerKind = controller.parse().map_err(py_err)?;
        let preset: GainPreset = gains.parse().map_err(py_err)?;
        let mut cfg = ScenarioConfig::paper();
        cfg.noise = noise;
        cfg.seed = seed;
        let physics_hz = 1.0 / cfg.dt;
        if !(log_hz.is_finite() && log_hz > 0.0 && log_hz <= physics_hz) {
            return Err(input_err(
                "log_hz",
                format!("must be in (0, {physics_hz}], got {log_hz}"),
            ));
        }
        let log_every = (physics_hz / log_hz).round().max(1.0) as u64;
        let model = Arc::new(Model::qms());
        let name = match kind {
            ControllerKind::Dob => gains,
            ControllerKind::Fmrlc => "qms",
        };
        let result = py
            .detach(|| {
                run_controller(
                    model,
                    &cfg,
                    kind,
                    &DobGains::preset(preset),
                    &FmrlcGains::qms(),
                    name,
                    log_every,
                )
            })
            .map_err(py_err)?;
        let json = serde_json::to_string(&result.summary)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let rows = result.log.len();
        let flat: Vec<f64> = result.log.iter().flat_map(|r| r.iter().copied()).collect();
        let log = mat2(py, flat, rows, TRAJECTORY_COLUMNS.len())?;
        Ok((json, log, TRAJECTORY_COLUMNS.to_vec()))
    })
}

extern "C" fn after_fork_in_child() {
    quadmanip_core::batch::force_sequential(true);
}

static FORK_HOOK: Once = Once::new();

/// Registers the fork hook: rayon's threads do not survive `fork()` (SB3's `SubprocVecEnv`
/// forks), so in a child every batch steps on the calling thread instead of deadlocking.
#[allow(unsafe_code)]
fn register_fork_hook() {
    FORK_HOOK.call_once(|| {
        // SAFETY: `pthread_atfork` only stores the function pointers; the child handler
        // stores to an atomic, which is async-signal-safe.
        unsafe {
            libc::pthread_atfork(None, None, Some(after_fork_in_child));
        }
    });
}

/// Native module.
/// The mean of the finite values of `values` (NaN if none): the one definition of every
/// report, `quadmanip eval`'s and `baselines.metrics`'.
#[pyfunction]
fn mean(values: PyReadonlyArray1<'_, f64>) -> f64 {
    match values.as_slice() {
        Ok(v) => summary::mean(v),
        Err(_) => summary::mean(&values.as_array().to_vec()),
    }
}

/// The `q`-th percentile (0..=100) of the finite values of `values`, interpolating linearly
/// (numpy's default); NaN if none are finite.
#[pyfunction]
fn percentile(values: PyReadonlyArray1<'_, f64>, q: f64) -> PyResult<f64> {
    if !(0.0..=100.0).contains(&q) {
        return Err(input_err("q", format!("must be in [0, 100], got {q}")));
    }
    Ok(match values.as_slice() {
        Ok(v) => summary::percentile(v, q),
        Err(_) => summary::percentile(&values.as_array().to_vec(), q),
    })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    register_fork_hook();
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyAsyncVecEnv>()?;
    m.add_class::<PyModel>()?;
    m.add_function(wrap_pyfunction!(task_ids, m)?)?;
    m.add_function(wrap_pyfunction!(action_modes, m)?)?;
    m.add_function(wrap_pyfunction!(termination_reasons, m)?)?;
    m.add_function(wrap_pyfunction!(episode_fields, m)?)?;
    m.add_function(wrap_pyfunction!(observation_layout, m)?)?;
    m.add_function(wrap_pyfunction!(step_columns, m)?)?;
    m.add_function(wrap_pyfunction!(default_config_json, m)?)?;
    m.add_function(wrap_pyfunction!(paper_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(mean, m)?)?;
    m.add_function(wrap_pyfunction!(percentile, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
