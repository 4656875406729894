//! A learned actuator model: a small network per joint that corrects the parametric channel's
//! motion, fitted from a log by `identify --learned` (in the manner of actuator networks,
//! Hwangbo et al. 2019; Egli & Hutter for hydraulic excavators).
//!
//! ```text
//! x_j(t) = [u_k(t - l) for the logged joints k, l ∈ COMMAND_LAGS; θ^c_j(t); v^c_j(t)]
//! r_j(t) = s_j·(f_j(x_j) - f_j(x_j with commands and speed zero))    (rad/s)
//! θ_j(t+1) = θ^c_j(t+1) + c_j(t+1),  c_j(t+1) = c_j(t) + h·r_j(t)
//! ```
//!
//! θ^c, v^c are the parametric channel's own angle and speed (its free run): the network
//! reads the model's state, never its own output, so the correction cannot feed back into
//! itself, and its fit has an exact gradient. Subtracting f at no command and no speed keeps a
//! machine at rest at rest. The parametric model stays the one IK and the residual are
//! designed on; only the plant (`Excavator::step`) runs the network.

use super::kinematics::{JOINT_NAMES, N_JOINTS};
use crate::error::Error;
use crate::simd::multiversion;
use crate::tensors::{Loaded, TensorBag};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

/// The commands a joint's network reads, control periods back (0.1 s apart at 0.05 s).
pub const COMMAND_LAGS: [usize; 5] = [0, 2, 4, 6, 8];
/// The command history the plant keeps: the oldest lag and the newest.
pub const HISTORY: usize = COMMAND_LAGS[COMMAND_LAGS.len() - 1] + 1;
/// The `format` metadata of a learned actuator file.
pub const FORMAT: &str = "excavator-rl learned actuator 1";

/// Input width of a joint's network for these command inputs.
pub fn n_inputs(inputs: &[bool; N_JOINTS]) -> usize {
    inputs.iter().filter(|&&on| on).count() * COMMAND_LAGS.len() + 2
}

/// Where `features` puts the angle in an input of `n_in`: the one input a machine at rest
/// keeps (the speed after it and the commands before it are zero).
pub fn angle_input(n_in: usize) -> usize {
    n_in - 2
}

/// Joint `j`'s raw input: the commands of `inputs` at `COMMAND_LAGS` (`hist(l)` the command
/// `l` periods back), then the channel's angle and speed. One definition for the plant and the fit.
pub fn features(inputs: &[bool; N_JOINTS], hist: impl Fn(usize) -> [f64; N_JOINTS], q: f64, v: f64, out: &mut [f32]) {
    let mut i = 0;
    for &l in &COMMAND_LAGS {
        let u = hist(l);
        for k in (0..N_JOINTS).filter(|&k| inputs[k]) {
            out[i] = u[k] as f32;
            i += 1;
        }
    }
    out[i] = q as f32;
    out[i + 1] = v as f32;
}

/// Width of a network's two hidden layers (fixed, so that the plant's pass keeps a layer in
/// registers).
pub const HIDDEN: usize = 32;

/// The layer widths of a joint's network on `n_in` inputs.
pub fn sizes(n_in: usize) -> Vec<usize> {
    vec![n_in, HIDDEN, HIDDEN, 1]
}

/// Its number of weights and biases.
pub fn param_count(n_in: usize) -> usize {
    sizes(n_in).windows(2).map(|w| (w[0] + 1) * w[1]).sum()
}

/// One joint's network: `sizes(n_in)`, ReLU hidden layers, a linear output, inputs standardised.
#[derive(Clone, Debug, PartialEq)]
pub struct JointNet {
    /// W_1, b_1, W_2, b_2, W_3, b_3, each W column-major n_in × n_out (the learner's MLP layout).
    pub params: Vec<f32>,
    pub in_mean: Vec<f32>,
    pub in_std: Vec<f32>,
    /// s_j: the output's scale, rad/s.
    pub out_scale: f32,
    /// Each W row-major (input by input), the layout the plant's pass reads contiguously.
    by_input: Vec<f32>,
    /// b_1 + Σ_i W_1[i]·z_i at rest over the inputs but the angle (commands and speed 0).
    rest_b1: Vec<f32>,
}

/// y = b + Σ_i x_i·W_i,: for two inputs at once, W row-major (n_in, N): the two accumulators
/// stay in registers over the inputs.
#[inline(always)]
fn layer2<const N: usize>(x: [&[f32]; 2], w: &[f32], b: &[f32]) -> [[f32; N]; 2] {
    let b: [f32; N] = b.try_into().expect("N biases");
    let (mut y0, mut y1) = (b, b);
    for (i, row) in w.chunks_exact(N).take(x[0].len()).enumerate() {
        let (a, c) = (x[0][i], x[1][i]);
        for ((p, q), r) in y0.iter_mut().zip(y1.iter_mut()).zip(row) {
            *p += a * r;
            *q += c * r;
        }
    }
    y0.iter_mut().chain(y1.iter_mut()).for_each(|v| *v = v.max(0.0));
    [y0, y1]
}

multiversion! {
    /// f(z) and f(z at rest) into `out` (the plant's hot loop). At rest only the angle's input
    /// is not a constant, so the rest's first layer is `rest_b1` + that row.
    fn two_passes(by_input: &[f32], rest_b1: &[f32], z: &[f32], out: &mut [f32; 2]) {
        let n_in = z.len();
        let (w1, rest) = by_input.split_at(n_in * HIDDEN);
        let (b1, rest) = rest.split_at(HIDDEN);
        let (w2, rest) = rest.split_at(HIDDEN * HIDDEN);
        let (b2, rest) = rest.split_at(HIDDEN);
        let (w3, b3) = rest.split_at(HIDDEN);
        let mut h1 = [[0.0f32; HIDDEN]; 2];
        h1[0].copy_from_slice(b1);
        for (i, row) in w1.chunks_exact(HIDDEN).enumerate() {
            h1[0].iter_mut().zip(row).for_each(|(y, w)| *y += z[i] * w);
        }
        let a = angle_input(n_in);
        let q_row = &w1[a * HIDDEN..(a + 1) * HIDDEN];
        for o in 0..HIDDEN {
            h1[0][o] = h1[0][o].max(0.0);
            h1[1][o] = (rest_b1[o] + z[a] * q_row[o]).max(0.0);
        }
        let h2 = layer2::<HIDDEN>([&h1[0], &h1[1]], w2, b2);
        for (o, h) in out.iter_mut().zip(&h2) {
            *o = b3[0] + h.iter().zip(w3).map(|(h, w)| h * w).sum::<f32>();
        }
    }
}

impl JointNet {
    pub fn new(params: Vec<f32>, in_mean: Vec<f32>, in_std: Vec<f32>, out_scale: f32) -> Self {
        let mut by_input = params.clone();
        let mut off = 0;
        for w in sizes(in_mean.len()).windows(2) {
            let (n_in, n_out) = (w[0], w[1]);
            for i in 0..n_in {
                for o in 0..n_out {
                    by_input[off + i * n_out + o] = params[off + o * n_in + i];
                }
            }
            off += (n_in + 1) * n_out;
        }
        let n = in_mean.len();
        let rest_b1 = (0..HIDDEN)
            .map(|o| {
                let at_rest =
                    (0..n).filter(|&i| i != angle_input(n)).map(|i| -in_mean[i] / in_std[i] * params[o * n + i]);
                params[n * HIDDEN + o] + at_rest.sum::<f32>()
            })
            .collect();
        Self { params, in_mean, in_std, out_scale, by_input, rest_b1 }
    }

    /// r_j = s_j·(f(x) - f(x at no command and no speed)), rad/s: `x` as `features` lays it
    /// out; `buf` holds its standardised copy.
    pub fn correction(&self, x: &[f32], buf: &mut [f32]) -> f64 {
        // at rest exactly: the two passes would differ in their rounding only
        let n = x.len();
        if x.iter().enumerate().all(|(i, &v)| i == angle_input(n) || v == 0.0) {
            return 0.0;
        }
        let z = &mut buf[..n];
        for (i, z) in z.iter_mut().enumerate() {
            *z = (x[i] - self.in_mean[i]) / self.in_std[i];
        }
        let mut out = [0.0; 2];
        two_passes(&self.by_input, &self.rest_b1, z, &mut out);
        (self.out_scale * (out[0] - out[1])) as f64
    }
}

/// The networks of the joints a log recorded, and whose commands they read.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnedActuator {
    /// The joints whose commands are inputs (the logged ones).
    pub inputs: [bool; N_JOINTS],
    /// A network per joint; none: the parametric channel alone.
    pub nets: [Option<JointNet>; N_JOINTS],
}

impl LearnedActuator {
    /// The file's tensors `{joint}.params`, `.in_mean`, `.in_std` (f32) and metadata
    /// `format`, `inputs`, `{joint}.sizes`, `{joint}.out_scale`, `checksum`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let mut bag = TensorBag::with_meta(HashMap::from([("format".to_string(), FORMAT.to_string())]));
        bag.put_json("inputs", &self.inputs);
        for (j, net) in self.nets.iter().enumerate() {
            let Some(n) = net else { continue };
            let name = JOINT_NAMES[j];
            bag.put_f32(&format!("{name}.params"), vec![n.params.len()], &n.params);
            bag.put_f32(&format!("{name}.in_mean"), vec![n.in_mean.len()], &n.in_mean);
            bag.put_f32(&format!("{name}.in_std"), vec![n.in_std.len()], &n.in_std);
            bag.put_json(&format!("{name}.sizes"), &sizes(n.in_mean.len()));
            bag.put_json(&format!("{name}.out_scale"), &n.out_scale);
        }
        bag.put_checksum();
        bag.write(path)
    }

    /// Read and check a file `write` wrote; errors name the file and what is wrong.
    pub fn read(path: &Path) -> Result<Self, Error> {
        let f = Loaded::read_bounded(path, crate::limits::MAX_LEARNED_BYTES, "learned actuator file")?;
        if f.meta("format")? != FORMAT {
            return Err(f.content_err(format!("not a learned actuator file (format is not {FORMAT:?})")));
        }
        if !f.checksum_matches()? {
            return Err(f.content_err("checksum does not match its content (a damaged or edited file)"));
        }
        let inputs: [bool; N_JOINTS] = f.json("inputs")?;
        let n_in = n_inputs(&inputs);
        let mut nets: [Option<JointNet>; N_JOINTS] = Default::default();
        for (j, net) in nets.iter_mut().enumerate() {
            let name = JOINT_NAMES[j];
            let Some(sizes) = f.json_opt::<Vec<usize>>(&format!("{name}.sizes"))? else { continue };
            if sizes != self::sizes(n_in) {
                let why = format!(
                    "{name}.sizes {sizes:?}: expected {:?} (the logged joints' commands, angle, speed)",
                    self::sizes(n_in)
                );
                return Err(f.content_err(why));
            }
            let n = JointNet::new(
                f.f32s(&format!("{name}.params"), &[param_count(n_in)])?,
                f.f32s(&format!("{name}.in_mean"), &[n_in])?,
                f.f32s(&format!("{name}.in_std"), &[n_in])?,
                f.json(&format!("{name}.out_scale"))?,
            );
            let finite = n.params.iter().chain(&n.in_mean).all(|x| x.is_finite()) && n.out_scale.is_finite();
            if !finite || !n.in_std.iter().all(|s| s.is_finite() && *s > 0.0) {
                return Err(f.content_err(format!("{name}: a weight that is not finite or a scale not positive")));
            }
            *net = Some(n);
        }
        Ok(Self { inputs, nets })
    }

    /// The scratch one `correction` needs: an input row and its standardised copy.
    pub fn scratch(&self) -> (Vec<f32>, Vec<f32>) {
        let n = n_inputs(&self.inputs);
        (vec![0.0; n], vec![0.0; n])
    }
}

/// `[actuator] learned = "FILE"`: the learned actuator file, beside the machine file that
/// names it. Written and compared as its path; the network is read when the config is.
#[derive(Clone, Debug, Default)]
pub struct Learned {
    pub path: String,
    pub model: Option<Arc<LearnedActuator>>,
}

impl Learned {
    /// Read the file `path` names (already resolved beside its machine file).
    pub fn load(&mut self) -> Result<(), Error> {
        if self.model.is_none() {
            self.model = Some(Arc::new(LearnedActuator::read(Path::new(&self.path))?));
        }
        Ok(())
    }
}

impl PartialEq for Learned {
    fn eq(&self, other: &Self) -> bool {
        self.path == other.path
    }
}

impl Serialize for Learned {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.path)
    }
}

impl<'de> Deserialize<'de> for Learned {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Self { path: String::deserialize(d)?, model: None })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net(n_in: usize, seed: u64) -> JointNet {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let params = (0..param_count(n_in)).map(|_| rng.random_range(-0.5..0.5)).collect();
        JointNet::new(params, vec![0.1; n_in], vec![0.5; n_in], 0.3)
    }

    /// No command and no speed: no correction, whatever the angle.
    #[test]
    fn rest_gives_no_correction() {
        let inputs = [false, true, true, true];
        let n = net(n_inputs(&inputs), 5);
        let mut x = vec![0.0; n_inputs(&inputs)];
        for q in [-1.0, 0.2, 1.3] {
            features(&inputs, |_| [0.0; N_JOINTS], q, 0.0, &mut x);
            assert_eq!(n.correction(&x, &mut [0.0; 34]), 0.0);
            features(&inputs, |l| [0.0, 0.5, 0.0, if l == 4 { -0.3 } else { 0.0 }], q, 0.0, &mut x);
            assert_ne!(n.correction(&x, &mut [0.0; 34]), 0.0);
        }
    }

    /// Written and read back, the same networks; a damaged file is refused by name.
    #[test]
    fn file_round_trip_and_damage() {
        let inputs = [false, true, true, true];
        let m = LearnedActuator { inputs, nets: [None, Some(net(17, 1)), None, Some(net(17, 2))] };
        let dir = std::env::temp_dir().join(format!("excavator-rl-learned-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.learned.safetensors");
        m.write(&p).unwrap();
        assert_eq!(LearnedActuator::read(&p).unwrap(), m);
        let mut bytes = std::fs::read(&p).unwrap();
        let at = bytes.len() - 3;
        bytes[at] ^= 0x40;
        std::fs::write(&p, &bytes).unwrap();
        let e = LearnedActuator::read(&p).unwrap_err();
        assert!(format!("{e:?}").contains("m.learned.safetensors") && format!("{e:?}").contains("checksum"), "{e:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
