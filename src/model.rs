//! Model files in safetensors.
//!
//! A policy file holds the actor: for layer l = 0, 1, ... the tensors `actor.{l}.weight`
//! (f32, shape [n_out, n_in], PyTorch's `nn.Linear` layout) and `actor.{l}.bias` ([n_out]);
//! hidden layers ReLU, output tanh: `a = tanh(W_L·relu(...relu(W_0·x + b_0)...) + b_L)`.
//! The metadata carries the resolved config (`config`, TOML), `obs_dim`, `act_dim`, the
//! observation layout and scales, so the policy can be deployed outside this tool.
//!
//! Files are written to a temporary file in the same directory, flushed, synced and renamed,
//! so a crash never leaves a half-written model under the final name.

use crate::config::Config;
use crate::env::excavator::{ANGLE_SCALE_RAD, ERR_SCALE_M, POS_SCALE_M, VEL_SCALE_M_S};
use crate::nn::{Mlp, OutAct};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

pub const FORMAT: &str = "excavator-rl/policy-v1";

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{file}: cannot read: {source}")]
    Io { file: String, source: std::io::Error },
    #[error("{file}: not a valid safetensors file: {reason}")]
    Format { file: String, reason: String },
    #[error("{file}: {reason}")]
    Content { file: String, reason: String },
}

/// Named f32/u8 tensors on their way to or from a file.
#[derive(Default)]
pub struct TensorBag {
    tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)>,
    pub meta: HashMap<String, String>,
}

impl TensorBag {
    pub fn with_meta(meta: HashMap<String, String>) -> Self {
        Self { tensors: Vec::new(), meta }
    }

    pub fn put_f32(&mut self, name: &str, shape: Vec<usize>, data: &[f32]) {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "{name}");
        let bytes = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.tensors.push((name.to_string(), Dtype::F32, shape, bytes));
    }

    pub fn put_u8(&mut self, name: &str, data: Vec<u8>) {
        self.tensors.push((name.to_string(), Dtype::U8, vec![data.len()], data));
    }

    /// The network's layers as `{prefix}.{l}.weight` [out, in] and `{prefix}.{l}.bias` [out].
    pub fn put_mlp(&mut self, prefix: &str, net: &Mlp) {
        for l in 0..net.n_layers() {
            let (w, b) = net.layer(l);
            // column-major (in × out) storage is row-major (out × in)
            self.put_f32(&format!("{prefix}.{l}.weight"), vec![net.sizes[l + 1], net.sizes[l]], w);
            self.put_f32(&format!("{prefix}.{l}.bias"), vec![net.sizes[l + 1]], b);
        }
    }

    /// Write atomically: temp file in the same directory, fsync, rename.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let views: Vec<(String, TensorView<'_>)> = self
            .tensors
            .iter()
            .map(|(n, dt, shape, data)| (n.clone(), TensorView::new(*dt, shape.clone(), data).expect("consistent")))
            .collect();
        let mut bytes = safetensors::serialize(views, Some(self.meta.clone())).map_err(std::io::Error::other)?;
        sort_header(&mut bytes)?;
        write_atomic(path, &bytes)
    }
}

/// The safetensors crate writes `__metadata__` in `HashMap` order, which changes from run to
/// run, so two writes of the same weights differed byte for byte. Re-emitting the JSON header
/// through serde_json's sorted map makes the file a function of its content; only the key
/// order changes, so the header keeps its length, padding and data offsets.
fn sort_header(bytes: &mut [u8]) -> std::io::Result<()> {
    let bad = |what: &str| std::io::Error::other(format!("safetensors header: {what}"));
    let n = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) as usize;
    let header = &mut bytes[8..8 + n];
    let json_len = header.iter().rposition(|&b| b != b' ').map_or(0, |i| i + 1);
    let value: serde_json::Value = serde_json::from_slice(&header[..json_len]).map_err(|e| bad(&e.to_string()))?;
    let sorted = serde_json::to_vec(&value).map_err(|e| bad(&e.to_string()))?;
    if sorted.len() != json_len {
        return Err(bad("length changed when sorted"));
    }
    header[..json_len].copy_from_slice(&sorted);
    Ok(())
}

/// Write `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    // make the rename itself durable
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// A parsed safetensors file held in memory, with errors that name the file.
pub struct Loaded {
    pub file: String,
    bytes: Vec<u8>,
}

impl Loaded {
    pub fn read(path: &Path) -> Result<Self, ModelError> {
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io { file: file.clone(), source })?;
        SafeTensors::deserialize(&bytes)
            .map_err(|e| ModelError::Format { file: file.clone(), reason: e.to_string() })?;
        Ok(Self { file, bytes })
    }

    fn st(&self) -> SafeTensors<'_> {
        SafeTensors::deserialize(&self.bytes).expect("validated in read")
    }

    pub fn content_err(&self, reason: impl Into<String>) -> ModelError {
        ModelError::Content { file: self.file.clone(), reason: reason.into() }
    }

    pub fn meta(&self, key: &str) -> Result<String, ModelError> {
        let (_, m) = SafeTensors::read_metadata(&self.bytes).expect("validated in read");
        m.metadata()
            .as_ref()
            .and_then(|m| m.get(key).cloned())
            .ok_or_else(|| self.content_err(format!("metadata key `{key}` missing")))
    }

    /// A tensor's raw bytes after checking its dtype and shape.
    fn raw(&self, name: &str, dtype: Dtype, shape: &[usize]) -> Result<Vec<u8>, ModelError> {
        let st = self.st();
        let t = st.tensor(name).map_err(|_| self.content_err(format!("tensor `{name}` missing")))?;
        if t.dtype() != dtype || t.shape() != shape {
            return Err(self.content_err(format!(
                "tensor `{name}` is {:?} {:?}, expected {dtype:?} {shape:?}",
                t.dtype(),
                t.shape()
            )));
        }
        Ok(t.data().to_vec())
    }

    pub fn f32s(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, ModelError> {
        let raw = self.raw(name, Dtype::F32, shape)?;
        Ok(raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    pub fn u8s(&self, name: &str, len: usize) -> Result<Vec<u8>, ModelError> {
        self.raw(name, Dtype::U8, &[len])
    }

    /// Load `{prefix}.*` into a network of the given widths, checking every shape.
    pub fn mlp(&self, prefix: &str, sizes: &[usize], out_act: OutAct) -> Result<Mlp, ModelError> {
        let mut params = Vec::with_capacity(Mlp::<f32>::count(sizes));
        for (l, w) in sizes.windows(2).enumerate() {
            params.extend(self.f32s(&format!("{prefix}.{l}.weight"), &[w[1], w[0]])?);
            params.extend(self.f32s(&format!("{prefix}.{l}.bias"), &[w[1]])?);
        }
        let net = Mlp { sizes: sizes.to_vec(), out_act, params };
        if !net.is_finite() {
            return Err(self.content_err(format!("`{prefix}` has non-finite weights")));
        }
        Ok(net)
    }

    /// The number of `{prefix}.{l}.weight` tensors.
    fn n_layers(&self, prefix: &str) -> usize {
        let st = self.st();
        (0..).take_while(|l| st.tensor(&format!("{prefix}.{l}.weight")).is_ok()).count()
    }
}

/// Metadata describing the observation of a config (what a deployment must feed the actor).
fn obs_layout(cfg: &Config) -> String {
    let mut s = format!(
        "tip_xyz/{POS_SCALE_M}m, target_xyz/{POS_SCALE_M}m, u_swing_boom_arm_bucket, \
         q_swing_boom_arm_bucket/{ANGLE_SCALE_RAD}rad, arm_tip_xyz/{POS_SCALE_M}m"
    );
    if cfg.env.obs_target_velocity {
        s += &format!(", target_vel_xyz/{VEL_SCALE_M_S}m_s");
    }
    if cfg.env.obs_tip_error {
        s += &format!(", (target-tip)_xyz/{ERR_SCALE_M}m");
    }
    if cfg.env.obs_polar_error {
        s +=
            &format!(", swing_to_target/{ANGLE_SCALE_RAD}rad, reach_error/{ERR_SCALE_M}m, height_error/{ERR_SCALE_M}m");
    }
    if cfg.env.obs_fine_error_scale_m > 0.0 {
        s += &format!(", tanh((target-tip)_xyz/{}m)", cfg.env.obs_fine_error_scale_m);
    }
    if cfg.env.obs_fine_term_errors {
        let f = cfg.env.obs_fine_error_scale_m;
        s +=
            &format!(", tanh(swing_arc_error/{f}m), tanh(arm_tip_error_reach_z/{f}m), tanh(bucket_error_reach_z/{f}m)");
    }
    if cfg.env.obs_joint_target_scale_rad > 0.0 {
        let r = cfg.env.obs_joint_target_scale_rad;
        s += &format!(
            ", tanh((ik(target)-q)_swing_boom_arm_bucket/{r}rad), qdot_ik(target)_swing_boom_arm_bucket/v_max_raise"
        );
    }
    if cfg.env.obs_joint_speed {
        s += ", qdot_swing_boom_arm_bucket/v_max_raise";
    }
    for k in 1..=cfg.env.obs_past_commands {
        s += &format!(", u(t-{k})_swing_boom_arm_bucket");
    }
    if cfg.env.obs_error_average_s > 0.0 {
        let (tau, scale) = (cfg.env.obs_error_average_s, cfg.env.obs_error_average_scale_m);
        s += &if scale > 0.0 {
            format!(", tanh(tip_error_xyz_average_{tau}s/{scale}m)")
        } else {
            format!(", tip_error_xyz_average_{tau}s/{ERR_SCALE_M}m")
        };
    }
    s
}

/// Metadata every model file carries.
pub fn policy_meta(cfg: &Config, obs_dim: usize, act_dim: usize) -> HashMap<String, String> {
    HashMap::from([
        ("format".to_string(), FORMAT.to_string()),
        ("config".to_string(), cfg.to_toml()),
        ("obs_dim".to_string(), obs_dim.to_string()),
        ("act_dim".to_string(), act_dim.to_string()),
        ("obs_layout".to_string(), obs_layout(cfg)),
        ("hidden_activation".to_string(), "relu".to_string()),
        ("output_activation".to_string(), "tanh".to_string()),
        (
            "action".to_string(),
            format!(
                "normalised velocity commands in [-1, 1]: swing, boom, arm, bucket; valve command = action x {:?}{}",
                cfg.env.action_scale,
                if cfg.env.deadband_compensation { ", through the inverse of the valve deadband" } else { "" }
            ),
        ),
    ])
}

/// Save a policy file: the actor and its metadata.
pub fn save_policy(path: &Path, actor: &Mlp, cfg: &Config) -> std::io::Result<()> {
    let mut bag = TensorBag::with_meta(policy_meta(cfg, actor.sizes[0], *actor.sizes.last().unwrap()));
    bag.put_mlp("actor", actor);
    bag.write(path)
}

/// A policy loaded from a file, with the config it was trained with.
pub struct Policy {
    pub actor: Mlp,
    pub config: Config,
}

/// Load a policy (or the actor of a training checkpoint).
pub fn load_policy(path: &Path) -> Result<Policy, ModelError> {
    let f = Loaded::read(path)?;
    let config = Config::parse(&format!("{} (metadata `config`)", f.file), &f.meta("config")?)
        .map_err(|e| f.content_err(e.to_string()))?;
    let obs_dim = config.env.obs_dim();
    let meta_obs: usize =
        f.meta("obs_dim")?.parse().map_err(|_| f.content_err("metadata `obs_dim` is not a number"))?;
    if meta_obs != obs_dim {
        return Err(f.content_err(format!("metadata obs_dim {meta_obs} disagrees with its config ({obs_dim})")));
    }
    let sizes = config.agent.actor_sizes(obs_dim, crate::sim::N_JOINTS);
    if f.n_layers("actor") != sizes.len() - 1 {
        return Err(f.content_err(format!(
            "has {} actor layers, its config says {} (sizes {sizes:?})",
            f.n_layers("actor"),
            sizes.len() - 1
        )));
    }
    let actor = f.mlp("actor", &sizes, OutAct::Tanh)?;
    Ok(Policy { actor, config })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn policy_round_trips_with_documented_layout() {
        let dir = std::env::temp_dir().join(format!("exrl-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cfg = Config::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let actor = Mlp::new(&cfg.agent.actor_sizes(17, 4), OutAct::Tanh, &mut rng);
        let path = dir.join("p.safetensors");
        save_policy(&path, &actor, &cfg).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let st = SafeTensors::deserialize(&bytes).unwrap();
        let mut names = st.names();
        names.sort();
        assert_eq!(names.len(), 8);
        let w0 = st.tensor("actor.0.weight").unwrap();
        assert_eq!(w0.shape(), &[180, 17]);
        assert_eq!(st.tensor("actor.3.weight").unwrap().shape(), &[4, 180]);
        assert_eq!(st.tensor("actor.3.bias").unwrap().shape(), &[4]);
        // row-major [out, in]: element (o=1, i=2) is W[i=2, o=1] of the column-major storage
        let w = f32::from_le_bytes(w0.data()[4 * (17 + 2)..4 * (17 + 3)].try_into().unwrap());
        assert_eq!(w, actor.params[17 + 2]);
        let back = load_policy(&path).unwrap();
        assert_eq!(back.actor, actor);
        assert_eq!(back.config, cfg);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn same_policy_gives_the_same_bytes() {
        // Each save builds its metadata `HashMap` anew (a new hash seed, a new iteration
        // order); the sorted header makes the files equal anyway.
        let dir = std::env::temp_dir().join(format!("exrl-model-bytes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cfg = Config::default();
        let actor =
            Mlp::new(&cfg.agent.actor_sizes(17, 4), OutAct::Tanh, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
        let files: Vec<Vec<u8>> = (0..4)
            .map(|i| {
                let path = dir.join(format!("p{i}.safetensors"));
                save_policy(&path, &actor, &cfg).unwrap();
                std::fs::read(&path).unwrap()
            })
            .collect();
        assert!(files.iter().all(|f| *f == files[0]));
        let n = u64::from_le_bytes(files[0][..8].try_into().unwrap()) as usize;
        let header = std::str::from_utf8(&files[0][8..8 + n]).unwrap();
        let keys = ["act_dim", "config", "format", "obs_dim"].map(|k| header.find(&format!("\"{k}\"")).unwrap());
        assert!(keys.is_sorted(), "metadata keys in sorted order: {keys:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
