//! Files in safetensors: named tensors plus string metadata, gathered in a `TensorBag` by
//! each component that saves its own state (`State`) and read back from a `Loaded` file.
//! Policy files and training checkpoints (`store`) are such files. Every file is written to
//! a temporary file in the same directory, synced and renamed (`files`), so a crash never leaves a
//! half-written file under the final name.

use crate::error::Error;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::collections::HashMap;
use std::path::Path;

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

    /// A value as JSON metadata under `key`.
    pub fn put_json(&mut self, key: &str, value: &impl Serialize) {
        self.meta.insert(key.to_string(), serde_json::to_string(value).expect("state serialises"));
    }

    /// Store a CRC-32 of the content so far (`digest`) as metadata `checksum`, for
    /// `Loaded::checksum_matches`.
    pub fn put_checksum(&mut self) {
        let text = checksum_text(self.digest());
        self.meta.insert(CHECKSUM.into(), text);
    }

    /// CRC-32 of every tensor (name, dtype, shape, bytes) and every metadata entry but
    /// `checksum`, each in name order: what `Loaded::digest` finds in the file written.
    fn digest(&self) -> u32 {
        let mut t: Vec<_> =
            self.tensors.iter().map(|(n, d, s, b)| (n.as_str(), *d, s.as_slice(), b.as_slice())).collect();
        t.sort_by(|a, b| a.0.cmp(b.0));
        digest(t.into_iter(), self.meta.iter().map(|(k, v)| (k.as_str(), v.as_str())))
    }

    /// Write atomically: temp file in the same directory, fsync, rename.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        crate::files::write_atomic(path, &self.to_bytes()?)
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> std::io::Result<Vec<u8>> {
        let views: Vec<(String, TensorView<'_>)> = self
            .tensors
            .iter()
            .map(|(n, dt, shape, data)| (n.clone(), TensorView::new(*dt, shape.clone(), data).expect("consistent")))
            .collect();
        let mut bytes = safetensors::serialize(views, Some(self.meta.clone())).map_err(std::io::Error::other)?;
        sort_header(&mut bytes)?;
        Ok(bytes)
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

/// A parsed safetensors file held in memory, with errors that name the file.
pub struct Loaded {
    pub file: String,
    bytes: Vec<u8>,
}

impl Loaded {
    pub fn read(path: &Path) -> Result<Self, Error> {
        Self::read_bounded(path, crate::limits::MAX_MODEL_BYTES, "model file")
    }

    /// `read` of a file of at most `max` bytes, called `what` in the error.
    pub fn read_bounded(path: &Path, max: u64, what: &str) -> Result<Self, Error> {
        let bytes = crate::limits::read_bounded(path, max, what)?;
        Self::from_bytes(path.display().to_string(), bytes)
    }

    /// A file's bytes already in memory; `file` names it in messages.
    pub fn from_bytes(file: String, bytes: Vec<u8>) -> Result<Self, Error> {
        SafeTensors::deserialize(&bytes)
            .map_err(|e| Error::Input(format!("{file}: not a valid safetensors file: {e}")))?;
        Ok(Self { file, bytes })
    }

    fn st(&self) -> SafeTensors<'_> {
        SafeTensors::deserialize(&self.bytes).expect("validated in read")
    }

    /// A problem with the file's content, naming the file.
    pub fn content_err(&self, reason: impl std::fmt::Display) -> Error {
        Error::Input(format!("{}: {reason}", self.file))
    }

    pub fn meta(&self, key: &str) -> Result<String, Error> {
        self.meta_opt(key).ok_or_else(|| self.content_err(format!("metadata key `{key}` missing")))
    }

    fn meta_opt(&self, key: &str) -> Option<String> {
        let (_, m) = SafeTensors::read_metadata(&self.bytes).expect("validated in read");
        m.metadata().as_ref().and_then(|m| m.get(key).cloned())
    }

    /// A tensor's raw bytes after checking its dtype and shape.
    fn raw(&self, name: &str, dtype: Dtype, shape: &[usize]) -> Result<Vec<u8>, Error> {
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

    pub fn f32s(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, Error> {
        let raw = self.raw(name, Dtype::F32, shape)?;
        Ok(raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    pub fn u8s(&self, name: &str, len: usize) -> Result<Vec<u8>, Error> {
        self.raw(name, Dtype::U8, &[len])
    }

    /// The JSON metadata under `key`.
    pub fn json<T: DeserializeOwned>(&self, key: &str) -> Result<T, Error> {
        self.parse_json(key, &self.meta(key)?)
    }

    /// The JSON metadata under `key`, none if the file has no such key.
    pub fn json_opt<T: DeserializeOwned>(&self, key: &str) -> Result<Option<T>, Error> {
        self.meta_opt(key).map(|text| self.parse_json(key, &text)).transpose()
    }

    fn parse_json<T: DeserializeOwned>(&self, key: &str, text: &str) -> Result<T, Error> {
        serde_json::from_str(text).map_err(|e| self.content_err(format!("metadata `{key}`: {e}")))
    }

    /// Whether the file's content is what its `checksum` was computed from (an error when it
    /// has none).
    pub fn checksum_matches(&self) -> Result<bool, Error> {
        Ok(self.meta(CHECKSUM)? == checksum_text(self.digest()))
    }

    /// `TensorBag::digest` of the file's content.
    fn digest(&self) -> u32 {
        let st = self.st();
        let mut t = st.tensors();
        t.sort_by(|a, b| a.0.cmp(&b.0));
        let (_, m) = SafeTensors::read_metadata(&self.bytes).expect("validated in read");
        let meta = m.metadata().clone().unwrap_or_default();
        digest(
            t.iter().map(|(n, v)| (n.as_str(), v.dtype(), v.shape(), v.data())),
            meta.iter().map(|(k, v)| (k.as_str(), v.as_str())),
        )
    }

    /// The number of `{prefix}.{l}.weight` tensors.
    pub fn n_layers(&self, prefix: &str) -> usize {
        let st = self.st();
        (0..).take_while(|l| st.tensor(&format!("{prefix}.{l}.weight")).is_ok()).count()
    }
}

/// The metadata key of the checksum (`TensorBag::put_checksum`).
const CHECKSUM: &str = "checksum";

/// The checksum's text for a digest.
fn checksum_text(digest: u32) -> String {
    format!("crc32:{digest:08x}")
}

/// CRC-32 of tensors (in name order) and metadata (sorted here, `CHECKSUM` left out), each
/// field length-prefixed so that no two contents run together alike.
fn digest<'a>(
    tensors: impl Iterator<Item = (&'a str, Dtype, &'a [usize], &'a [u8])>,
    meta: impl Iterator<Item = (&'a str, &'a str)>,
) -> u32 {
    let mut h = crc32fast::Hasher::new();
    let mut field = |b: &[u8]| {
        h.update(&(b.len() as u64).to_le_bytes());
        h.update(b);
    };
    for (name, dtype, shape, data) in tensors {
        field(name.as_bytes());
        field(format!("{dtype:?}{shape:?}").as_bytes());
        field(data);
    }
    let mut meta: Vec<_> = meta.filter(|(k, _)| *k != CHECKSUM).collect();
    meta.sort();
    for (k, v) in meta {
        field(k.as_bytes());
        field(v.as_bytes());
    }
    h.finalize()
}

/// A component that saves its own state into a bag under a name prefix and restores it from
/// a file. The component restoring is built from the same config as the one that saved, so
/// it knows the shapes to expect and checks them.
pub trait State {
    fn save_state(&self, prefix: &str, bag: &mut TensorBag);
    fn load_state(&mut self, prefix: &str, file: &Loaded) -> Result<(), Error>;
}
