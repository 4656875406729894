//! `excavator_rl._core`: the simulator and `eval` for Python. The gymnasium classes are in
//! `excavator_rl/__init__.py`; this module steps the environments and converts arrays.

use excavator_rl::Error;
use excavator_rl::config::Config;
use excavator_rl::evaluate::{ControllerKind, EvalOptions, evaluate as eval_paths};
use excavator_rl::rl::env::Env as _;
use excavator_rl::setup;
use excavator_rl::task::env::ExcavatorEnv;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

fn py_err(e: Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A config from a file, a preset name or TOML text, then `section.key=value` overrides,
/// validated as the CLI validates them.
fn load_config(config: &str, overrides: &[String]) -> PyResult<Config> {
    // a file on disk wins; else TOML text has a newline or a `key = value`, a preset name neither
    let on_disk = excavator_rl::files::on_disk(Path::new(config));
    let text_like = !on_disk && (config.contains('\n') || config.contains('='));
    let cfg = if text_like { Config::parse("<config string>", config) } else { Config::load(Path::new(config)) };
    cfg.and_then(|c| c.with_overrides(overrides)).map_err(py_err)
}

/// One environment: the CLI's `ExcavatorEnv`, built from the same config.
#[pyclass(unsendable)]
struct Env {
    env: ExcavatorEnv,
    obs: Vec<f32>,
    layout: String,
    config: String,
    episode_steps: usize,
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (config, overrides=Vec::new()))]
    fn new(config: &str, overrides: Vec<String>) -> PyResult<Self> {
        let cfg = load_config(config, &overrides)?;
        let env = setup::env(&cfg);
        let layout = serde_json::to_string(&cfg.env.obs.layout()).expect("layout serialises");
        let episode_steps = cfg.env.episode_steps;
        Ok(Self { obs: vec![0.0; env.obs_dim()], env, layout, config: cfg.to_toml(), episode_steps })
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }

    /// The observation layout (JSON), as in a model file's `obs_layout`.
    #[getter]
    fn obs_layout(&self) -> &str {
        &self.layout
    }

    /// The resolved config (TOML), overrides applied.
    #[getter]
    fn config(&self) -> &str {
        &self.config
    }

    /// The config's episode length (`env.episode_steps`): the env truncates there.
    #[getter]
    fn max_episode_steps(&self) -> usize {
        self.episode_steps
    }

    #[getter]
    fn component_names(&self) -> Vec<&'static str> {
        self.env.component_names().to_vec()
    }

    /// Start an episode; all its randomness comes from `seed`.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> Bound<'py, PyArray1<f32>> {
        self.env.reset(seed, &mut self.obs);
        PyArray1::from_slice(py, &self.obs)
    }

    /// (obs, reward, terminated, truncated, reward terms, reward components).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool, Vec<f64>, Vec<f64>)> {
        let a = action.as_slice()?;
        check_action(a, self.env.act_dim())?;
        let s = self.env.step(a, &mut self.obs);
        let obs = PyArray1::from_slice(py, &self.obs);
        Ok((obs, s.reward, s.terminated, s.truncated, self.env.reward_terms().to_vec(), self.env.components().to_vec()))
    }

    /// Boom tip, bucket pivot, bucket tip and target, m (world frame), for drawing.
    fn points(&self) -> [[f64; 3]; 4] {
        let p = self.env.machine().pose();
        let t = self.env.target();
        [p.boom_tip.into(), p.arm_tip.into(), p.tip.into(), [t.x, t.y, t.z]]
    }
}

fn check_action(a: &[f32], act_dim: usize) -> PyResult<()> {
    if a.len() != act_dim || !a.iter().all(|x| x.is_finite()) {
        let bad = a.iter().filter(|x| !x.is_finite()).count();
        return Err(PyValueError::new_err(format!(
            "action: expected {act_dim} finite numbers, got {} ({bad} not finite)",
            a.len()
        )));
    }
    Ok(())
}

/// `n` environments stepped together. An episode that ends is restarted at once (its final
/// observation is returned beside the first of the next); episode k of env i has the seed
/// drawn k-th from a ChaCha8 stream i of the vector's seed.
#[pyclass(unsendable)]
struct VecEnv {
    envs: Vec<ExcavatorEnv>,
    seeds: Vec<ChaCha8Rng>,
    obs_dim: usize,
    obs: Vec<f32>, // (n, obs_dim), row-major
    final_obs: Vec<f32>,
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (num_envs, config, overrides=Vec::new()))]
    fn new(num_envs: usize, config: &str, overrides: Vec<String>) -> PyResult<Self> {
        if num_envs == 0 || num_envs > 65_536 {
            return Err(PyValueError::new_err(format!("num_envs {num_envs}: expected 1..=65536")));
        }
        let cfg = load_config(config, &overrides)?;
        setup::check_env_memory(&cfg, num_envs, "VectorEnv").map_err(py_err)?;
        let envs: Vec<ExcavatorEnv> = (0..num_envs).map(|_| setup::env(&cfg)).collect();
        let obs_dim = envs[0].obs_dim();
        Ok(Self {
            envs,
            seeds: Vec::new(),
            obs_dim,
            obs: vec![0.0; num_envs * obs_dim],
            final_obs: vec![f32::NAN; num_envs * obs_dim],
        })
    }

    /// Restart every env from the seed streams of `seed`; (n, obs_dim).
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let d = self.obs_dim;
        self.seeds = (0..self.envs.len())
            .map(|i| {
                let mut r = ChaCha8Rng::seed_from_u64(seed);
                r.set_stream(i as u64);
                r
            })
            .collect();
        for (i, env) in self.envs.iter_mut().enumerate() {
            env.reset(self.seeds[i].next_u64(), &mut self.obs[i * d..(i + 1) * d]);
        }
        self.array(py, false)
    }

    /// Step every env with its row of `actions` (n, 4): (obs, rewards, terminated,
    /// truncated, final_obs); a row of `final_obs` is NaN unless that env's episode ended.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray2<f32>>,
    )> {
        let (n, d) = (self.envs.len(), self.obs_dim);
        if self.seeds.is_empty() {
            return Err(PyValueError::new_err("step before reset"));
        }
        let shape = actions.shape();
        if shape != [n, 4] {
            return Err(PyValueError::new_err(format!("actions: expected shape ({n}, 4), got {shape:?}")));
        }
        let a = actions.as_slice()?; // C order: row i is env i's action
        // every row checked before any env steps: a bad row leaves the vector as it was
        a.chunks(4).try_for_each(|act| check_action(act, 4))?;
        let (mut rew, mut term, mut trunc) = (vec![0.0; n], vec![false; n], vec![false; n]);
        for (i, env) in self.envs.iter_mut().enumerate() {
            let act = &a[i * 4..(i + 1) * 4];
            let obs = &mut self.obs[i * d..(i + 1) * d];
            let s = env.step(act, obs);
            (rew[i], term[i], trunc[i]) = (s.reward, s.terminated, s.truncated);
            let fin = &mut self.final_obs[i * d..(i + 1) * d];
            if s.terminated || s.truncated {
                fin.copy_from_slice(obs);
                env.reset(self.seeds[i].next_u64(), obs);
            } else {
                fin.fill(f32::NAN);
            }
        }
        Ok((
            self.array(py, false)?,
            PyArray1::from_vec(py, rew),
            PyArray1::from_vec(py, term),
            PyArray1::from_vec(py, trunc),
            self.array(py, true)?,
        ))
    }
}

impl VecEnv {
    fn array<'py>(&self, py: Python<'py>, fin: bool) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let src = if fin { &self.final_obs } else { &self.obs };
        PyArray1::from_slice(py, src).reshape([self.envs.len(), self.obs_dim])
    }
}

/// `eval --format json`'s `results`, as JSON text: a policy file or shipped name (`model`),
/// or `controller="ik"` (designed on `controller_machine` if given), along `traj` specs,
/// optionally on the machine of `config`.
#[pyfunction]
#[pyo3(signature = (model=None, controller=None, traj=vec!["all".to_string()], config=None, controller_machine=None))]
fn evaluate(
    py: Python<'_>,
    model: Option<PathBuf>,
    controller: Option<&str>,
    traj: Vec<String>,
    config: Option<PathBuf>,
    controller_machine: Option<PathBuf>,
) -> PyResult<String> {
    let controller = match controller {
        None | Some("policy") => ControllerKind::Policy,
        Some("ik") => ControllerKind::Ik,
        Some(other) => {
            return Err(PyValueError::new_err(format!("controller {other:?}: expected \"ik\" or \"policy\"")));
        }
    };
    let opts = EvalOptions {
        model,
        controller,
        traj,
        config,
        out: None,
        log_obs: false,
        sets: Vec::new(),
        controller_machine,
    };
    // Ctrl-C between paths raises KeyboardInterrupt (a path's rollout is short)
    let mut interrupt = None;
    let mut between = || {
        py.check_signals().map_err(|e| {
            interrupt = Some(e);
            Error::Stopped("interrupted".into())
        })
    };
    let done = eval_paths(&opts, &mut between);
    if let Some(e) = interrupt {
        return Err(e);
    }
    let done = done.map_err(py_err)?;
    for n in &done.notes {
        eprintln!("{n}"); // as the CLI says it: on stderr, every time
    }
    Ok(serde_json::to_string(&done.metrics).expect("metrics serialise"))
}

/// A policy file or shipped model, acting as `excavator-rl act` does (the same loader, the
/// same forward pass, one observation at a time: the same f32 bits).
#[pyclass(unsendable)]
struct Policy {
    policy: excavator_rl::store::policy::Policy,
    ws: excavator_rl::nn::Workspace,
    layout: String,
}

#[pymethods]
impl Policy {
    #[new]
    fn new(model: PathBuf) -> PyResult<Self> {
        let policy = excavator_rl::store::policy::load_policy(&model).map_err(py_err)?;
        let layout = serde_json::to_string(&policy.config.env.obs.layout()).expect("layout serialises");
        Ok(Self { ws: policy.actor.workspace(1), policy, layout })
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.policy.actor.sizes[0]
    }

    /// The observation layout (JSON), as in the file's `obs_layout`.
    #[getter]
    fn obs_layout(&self) -> &str {
        &self.layout
    }

    /// The actions (n, 4) on observations (n, obs_dim).
    fn act<'py>(&mut self, py: Python<'py>, obs: PyReadonlyArray2<'py, f32>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (n, dim) = (obs.shape()[0], obs.shape()[1]);
        if dim != self.obs_dim() {
            return Err(PyValueError::new_err(format!(
                "observations: {dim} columns, the policy takes {}",
                self.obs_dim()
            )));
        }
        let obs = obs.as_array();
        let mut out = vec![0f32; n * 4];
        let mut row = vec![0f32; dim];
        for (i, o) in obs.outer_iter().enumerate() {
            row.iter_mut().zip(o.iter()).for_each(|(r, v)| *r = *v);
            // as `act` refuses them (its JSON has no NaN): a NaN can come out finite (ReLU)
            if let Some(k) = row.iter().position(|v| !v.is_finite()) {
                return Err(PyValueError::new_err(format!("observation {i}: column {k} is {}, not finite", row[k])));
            }
            let a = self.policy.act(&mut self.ws, &row).ok_or_else(|| {
                PyValueError::new_err(format!(
                    "observation {i}: the policy's action is not finite (an input far outside the observation's scale)"
                ))
            })?;
            out[i * 4..i * 4 + 4].copy_from_slice(&a);
        }
        PyArray1::from_vec(py, out).reshape([n, 4])
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<Env>()?;
    m.add_class::<Policy>()?;
    m.add_class::<VecEnv>()?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    Ok(())
}
