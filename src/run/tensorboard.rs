//! The run's TensorBoard event file, written beside progress.csv from the same rows: TFRecord
//! framing (length, masked CRC-32C of it, the record, masked CRC-32C of it) around `Event`
//! protobufs (tensorflow/core/util/event.proto, the fields a scalar needs).
//! `tensorboard --logdir runs` shows each run under its directory's name.

use super::progress;
use crate::error::Error;
use prost::Message;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The event file's name in the run directory (TensorBoard reads files whose name holds
/// `tfevents`).
pub const FILE: &str = "events.out.tfevents.excavator-rl";

#[derive(Clone, PartialEq, Message)]
struct Event {
    #[prost(double, tag = "1")]
    wall_time: f64,
    #[prost(int64, tag = "2")]
    step: i64,
    #[prost(oneof = "What", tags = "3, 5")]
    what: Option<What>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
enum What {
    #[prost(string, tag = "3")]
    FileVersion(String),
    #[prost(message, tag = "5")]
    Summary(Summary),
}

#[derive(Clone, PartialEq, Message)]
struct Summary {
    #[prost(message, repeated, tag = "1")]
    value: Vec<Value>,
}

#[derive(Clone, PartialEq, Message)]
struct Value {
    #[prost(string, tag = "1")]
    tag: String,
    // a oneof in summary.proto: written even when 0.0 (a plain proto3 float would not be)
    #[prost(oneof = "Scalar", tags = "2")]
    value: Option<Scalar>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
enum Scalar {
    #[prost(float, tag = "2")]
    SimpleValue(f32),
}

/// The TensorBoard tag of a progress.csv column, grouped as the UI groups by prefix: the
/// evaluations under `eval/`, the reward's components under `reward/`, the speed under
/// `perf/`, the rest under `train/`; none for the step (the x axis) and the wall time (each
/// event's own).
pub fn tag(column: &str) -> Option<String> {
    match column {
        "step" | "wall_s" => None,
        "steps_per_s" => Some("perf/steps_per_s".into()),
        c if c.starts_with("eval_") => Some(format!("eval/{}", &c[5..])),
        c if crate::task::env::COMPONENTS.contains(&c) => Some(format!("reward/{c}")),
        c => Some(format!("train/{c}")),
    }
}

/// CRC-32C masked as TFRecord masks it (a CRC of data holding CRCs stays informative).
fn masked_crc(data: &[u8]) -> u32 {
    let c = crc32c::crc32c(data);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// `event` in TFRecord framing.
fn record(event: &Event) -> Vec<u8> {
    let data = event.encode_to_vec();
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend(len);
    out.extend(masked_crc(&len).to_le_bytes());
    out.extend(&data);
    out.extend(masked_crc(&data).to_le_bytes());
    out
}

/// The events of a file, up to its first incomplete or damaged record (a crash's partial
/// append).
fn read_events(bytes: &[u8]) -> Vec<Event> {
    let mut out = Vec::new();
    let mut rest = bytes;
    while rest.len() >= 12 {
        let (len, crc) = (&rest[..8], u32::from_le_bytes(rest[8..12].try_into().expect("4 bytes")));
        let n = u64::from_le_bytes(len.try_into().expect("8 bytes"));
        if crc != masked_crc(len) || n > (rest.len() - 16) as u64 {
            break;
        }
        let (data, tail) = rest[12..].split_at(n as usize);
        let crc = u32::from_le_bytes(tail[..4].try_into().expect("4 bytes"));
        let Ok(event) =
            Event::decode(data).map_err(|_| ()).and_then(|e| (crc == masked_crc(data)).then_some(e).ok_or(()))
        else {
            break;
        };
        out.push(event);
        rest = &tail[4..];
    }
    out
}

fn unix_time_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

fn file_version() -> Event {
    Event { wall_time: unix_time_s(), step: 0, what: Some(What::FileVersion("brain.Event:2".into())) }
}

/// A new run's event file: the version record only.
pub fn create(dir: &Path) -> Result<(), Error> {
    let path = dir.join(FILE);
    crate::files::write_atomic(&path, &record(&file_version())).map_err(|e| Error::io("write", &path, e))
}

/// Keep the events up to `step` (a resume from a checkpoint taken at `step`, after
/// `progress::truncate`). progress.csv is the record: an event file that lost some of its rows
/// (deleted, cut short, overwritten) is rebuilt from it, not continued with a gap.
pub fn truncate(dir: &Path, step: u64) -> Result<(), Error> {
    let path = dir.join(FILE);
    let mut events = read_events(&std::fs::read(&path).unwrap_or_default());
    events.retain(|e| e.step as u64 <= step || e.what.as_ref().is_some_and(|w| matches!(w, What::FileVersion(_))));
    let version_read = events.first().is_some_and(|e| matches!(e.what, Some(What::FileVersion(_))));
    if !version_read {
        events.insert(0, file_version());
    }
    let table = progress::read(dir);
    let rows: Vec<&(u64, Vec<Option<f64>>)> = table.rows.iter().filter(|r| r.0 <= step).collect();
    let have = events.iter().filter(|e| matches!(e.what, Some(What::Summary(_)))).map(|e| e.step as u64);
    if !have.eq(rows.iter().map(|r| r.0)) {
        let wall_s = |values: &[Option<f64>]| table.column("wall_s").and_then(|c| values[c]).unwrap_or(0.0);
        // the run's start: the version record's time, else now less the last row's wall_s
        let start =
            if version_read { events[0].wall_time } else { unix_time_s() - rows.last().map_or(0.0, |r| wall_s(&r.1)) };
        events.truncate(1);
        for (step, values) in rows {
            let value = summary(table.columns.iter().map(String::as_str).zip(values.iter().copied()));
            let what = Some(What::Summary(value));
            events.push(Event { wall_time: start + wall_s(values), step: *step as i64, what });
        }
    }
    let out: Vec<u8> = events.iter().flat_map(record).collect();
    crate::files::write_atomic(&path, &out).map_err(|e| Error::io("write", &path, e))
}

/// A summary of the tagged columns' finite values.
fn summary<'a>(values: impl Iterator<Item = (&'a str, Option<f64>)>) -> Summary {
    let value = values
        .filter_map(|(c, v)| {
            Some(Value { tag: tag(c)?, value: Some(Scalar::SimpleValue(v.filter(|v| v.is_finite())? as f32)) })
        })
        .collect();
    Summary { value }
}

/// The steps of the summary events in the event file of the run in `dir`, in file order.
pub fn steps(dir: &Path) -> Vec<u64> {
    let events = read_events(&std::fs::read(dir.join(FILE)).unwrap_or_default());
    events.iter().filter(|e| matches!(e.what, Some(What::Summary(_)))).map(|e| e.step as u64).collect()
}

/// Appends a progress row's finite values to the run's event file.
pub struct Writer {
    file: std::fs::File,
    path: PathBuf,
}

impl Writer {
    pub fn open(dir: &Path) -> Result<Writer, Error> {
        let path = dir.join(FILE);
        let file = std::fs::OpenOptions::new().append(true).open(&path).map_err(|e| Error::io("open", &path, e))?;
        Ok(Writer { file, path })
    }

    /// One event at `row.step` with a value per tagged column (`progress::columns` order).
    pub fn write(&mut self, row: &progress::Row) -> Result<(), Error> {
        let value = summary(progress::columns().into_iter().zip(row.values()));
        let event = Event { wall_time: unix_time_s(), step: row.step as i64, what: Some(What::Summary(value)) };
        self.file.write_all(&record(&event)).map_err(|e| Error::io("write", &self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CRC-32C's check value, and the mask of TFRecord (tensorflow/core/lib/hash/crc32c.h:
    /// rotate right by 15, add 0xa282ead8) on the 8-byte length of a 0-byte record.
    #[test]
    fn crc_is_crc32c_masked() {
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        // the value of tensorboard's own writer (tensorflow_stub's masked_crc32c)
        assert_eq!(masked_crc(&0u64.to_le_bytes()), 0x0798_0329);
    }

    /// Records read back as written; a truncated tail and a flipped byte end the reading
    /// there, and truncation keeps the version and the events up to the step.
    #[test]
    fn records_round_trip_and_damage_stops_reading() {
        let ev = |step, x: f32| Event {
            wall_time: 1.5,
            step,
            what: Some(What::Summary(Summary {
                value: vec![Value { tag: "train/return".into(), value: Some(Scalar::SimpleValue(x)) }],
            })),
        };
        let events = vec![file_version(), ev(10, 0.0), ev(20, -3.0), ev(30, 2.0)];
        let bytes: Vec<u8> = events.iter().flat_map(record).collect();
        assert_eq!(read_events(&bytes), events);
        assert_eq!(read_events(&bytes[..bytes.len() - 3]), events[..3]);
        let mut flipped = bytes.clone();
        let at = record(&events[0]).len() + record(&events[1]).len() + 14;
        flipped[at] ^= 1;
        assert_eq!(read_events(&flipped), events[..2]);
        // a 0.0 value is on the wire (field 2, fixed32), not dropped as a proto3 default
        let zero = Value { tag: "t".into(), value: Some(Scalar::SimpleValue(0.0)) };
        assert_eq!(zero.encode_to_vec(), [0x0a, 1, b't', 0x15, 0, 0, 0, 0]);

        let dir = std::env::temp_dir().join(format!("exc-tb-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(FILE), &bytes[..bytes.len() - 3]).unwrap();
        std::fs::write(dir.join("progress.csv"), "step,wall_s,return\n10,1,0\n").unwrap();
        truncate(&dir, 15).unwrap();
        assert_eq!(read_events(&std::fs::read(dir.join(FILE)).unwrap()), events[..2]);
        // garbage in place of the file: the rows of progress.csv come back as events
        std::fs::write(dir.join(FILE), b"not a record").unwrap();
        std::fs::write(dir.join("progress.csv"), "step,wall_s,return\n10,1,-2.5\n20,2,\n").unwrap();
        truncate(&dir, 15).unwrap();
        let back = read_events(&std::fs::read(dir.join(FILE)).unwrap());
        assert_eq!(back.len(), 2);
        assert!(matches!(back[0].what, Some(What::FileVersion(_))));
        assert_eq!((back[1].step, back[1].what.clone()), (10, ev(10, -2.5).what));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn every_column_but_the_axes_has_a_tag_of_its_group() {
        let tags: Vec<String> = progress::columns().into_iter().filter_map(tag).collect();
        assert_eq!(tags.len(), progress::columns().len() - 2);
        assert!(tags.contains(&"eval/linear_rmse_cm".to_string()));
        assert!(tags.contains(&"train/critic_loss".to_string()));
        assert!(tags.contains(&"reward/r_swg".to_string()));
    }
}
