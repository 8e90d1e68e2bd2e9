//! Flight logs: recognising a log from its content and decoding it into typed columns.
//!
//! Owns: the log formats of the flight stacks (recognition, decoding, the damage report of a
//! damaged file) and the ULog writer. Leaves to others: turning columns into identification
//! data (resampling, frames, experiments: the Python layer `quadid.logs`), the estimators
//! ([`crate::ident`]), file access (callers hand over bytes).
//!
//! One data model serves every format: a [`Log`] holds [`Topic`]s (a PX4 uORB topic
//! instance, an ArduPilot message type, a Betaflight frame kind), each with named typed
//! [`Column`]s, plus parameters, info, logged text, dropouts and the damage report
//! ([`Log::complete`], [`Log::skipped`]). A reader implements [`LogReader`] for one [`Format`];
//! [`read`] recognises the format with [`detect`] and dispatches.
//!
//! - [`ulog`]: the PX4 ULog reader (format of the PX4 developer guide, file version 1).
//! - [`ulog_writer`]: a ULog writer, for logs with known truth.
//! - [`blackbox`]: the Betaflight / INAV / Cleanflight blackbox reader (several logs per file:
//!   [`read`] decodes the first, [`read_log`] log `k`, [`log_count`] counts them).
//! - [`dataflash`]: the ArduPilot DataFlash readers, binary `.bin` and text `.log`.
//! - [`dataflash_writer`]: a DataFlash `.bin` writer, for logs with known truth.
//!
//! The contract of every reader: the input is a byte slice (a memory map or one read of the
//! file), never copied as a whole; every size read from the file is checked against the bytes
//! actually present before anything is allocated; a damaged or truncated tail never fails the
//! read: the valid prefix is returned with `complete = false` and the skipped byte ranges with
//! their reasons; bytes that are not a log of the expected format are an [`Error::LogFormat`]
//! naming the format expected and the bytes found.

pub mod blackbox;
pub mod dataflash;
pub mod dataflash_writer;
pub mod ulog;
pub mod ulog_writer;

use std::collections::HashMap;

use crate::error::{Error, Result};

/// The log formats quadid recognises from their first bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// PX4 ULog (`.ulg`): magic `ULog\x01\x12\x35`.
    Ulog,
    /// ArduPilot DataFlash binary (`.bin`): messages start with `0xA3 0x95`, the first is FMT (0x80).
    DataFlashBinary,
    /// ArduPilot DataFlash text (`.log`): lines `FMT, ...` define the records.
    DataFlashText,
    /// Betaflight / INAV / Cleanflight blackbox: header lines `H Product:Blackbox flight data recorder`.
    Blackbox,
}

impl Format {
    /// The name used in messages and by the Python layer.
    pub fn name(self) -> &'static str {
        match self {
            Format::Ulog => "PX4 ULog",
            Format::DataFlashBinary => "ArduPilot DataFlash (binary)",
            Format::DataFlashText => "ArduPilot DataFlash (text)",
            Format::Blackbox => "Betaflight blackbox",
        }
    }

    /// Short stable key (`ulog`, `dataflash`, `dataflash_text`, `blackbox`).
    pub fn key(self) -> &'static str {
        match self {
            Format::Ulog => "ulog",
            Format::DataFlashBinary => "dataflash",
            Format::DataFlashText => "dataflash_text",
            Format::Blackbox => "blackbox",
        }
    }
}

/// How many bytes [`detect`] looks at for the text formats (ArduPilot text logs start with a
/// few banner lines before the first `FMT,`).
pub const DETECT_WINDOW: usize = 4096;

/// The format of `bytes`, from their content alone; `None` when no known format matches.
pub fn detect(bytes: &[u8]) -> Option<Format> {
    if bytes.starts_with(&ulog::MAGIC) {
        return Some(Format::Ulog);
    }
    // DataFlash binary: header 0xA3 0x95, then the FMT message (id 0x80) that defines FMT itself.
    if bytes.len() >= 3 && bytes[0] == 0xA3 && bytes[1] == 0x95 && bytes[2] == 0x80 {
        return Some(Format::DataFlashBinary);
    }
    let head = &bytes[..bytes.len().min(DETECT_WINDOW)];
    if find(head, b"H Product:Blackbox flight data recorder").is_some() {
        return Some(Format::Blackbox);
    }
    if head.starts_with(b"FMT, ") || find(head, b"\nFMT, ").is_some() {
        return Some(Format::DataFlashText);
    }
    None
}

/// First index of `needle` in `hay`.
pub(crate) fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    if needle.is_empty() || hay.len() < needle.len() {
        return None;
    }
    hay.windows(needle.len()).position(|w| w == needle)
}

/// The first bytes of a file as a short printable description for error messages.
pub fn describe_bytes(bytes: &[u8]) -> String {
    if bytes.is_empty() {
        return "an empty file".to_string();
    }
    let n = bytes.len().min(16);
    let hex: Vec<String> = bytes[..n].iter().map(|b| format!("{b:02x}")).collect();
    let text: String = bytes[..n].iter().map(|&b| if (0x20..0x7f).contains(&b) { b as char } else { '.' }).collect();
    format!("{} bytes starting with {} (\"{}\")", bytes.len(), hex.join(" "), text)
}

/// What to decode. Topics and fields not selected are skipped over, never decoded.
#[derive(Debug, Clone, Default)]
pub struct Selection {
    /// Topic names to decode; `None` decodes every topic.
    pub topics: Option<Vec<String>>,
    /// Per topic, the fields to decode (the timestamp is always decoded); a topic not in the
    /// map gets all its fields.
    pub fields: HashMap<String, Vec<String>>,
}

impl Selection {
    /// Every topic, every field.
    pub fn all() -> Self {
        Selection::default()
    }

    /// Whether topic `name` is to be decoded.
    pub fn wants_topic(&self, name: &str) -> bool {
        match &self.topics {
            None => true,
            Some(t) => t.iter().any(|x| x == name),
        }
    }
}

/// The scalar type of a column, as the format stores it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ScalarType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
    /// One byte, 0 or 1 (stored as `I8` columns, as pyulog does).
    Bool,
    /// One byte of text (stored as `I8` columns, as pyulog does).
    Char,
}

impl ScalarType {
    /// Size in bytes.
    pub fn size(self) -> usize {
        match self {
            ScalarType::I8 | ScalarType::U8 | ScalarType::Bool | ScalarType::Char => 1,
            ScalarType::I16 | ScalarType::U16 => 2,
            ScalarType::I32 | ScalarType::U32 | ScalarType::F32 => 4,
            ScalarType::I64 | ScalarType::U64 | ScalarType::F64 => 8,
        }
    }
}

/// One decoded column: the values of one field over the records of a topic.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    I8(Vec<i8>),
    U8(Vec<u8>),
    I16(Vec<i16>),
    U16(Vec<u16>),
    I32(Vec<i32>),
    U32(Vec<u32>),
    I64(Vec<i64>),
    U64(Vec<u64>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

impl Column {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            Column::I8(v) => v.len(),
            Column::U8(v) => v.len(),
            Column::I16(v) => v.len(),
            Column::U16(v) => v.len(),
            Column::I32(v) => v.len(),
            Column::U32(v) => v.len(),
            Column::I64(v) => v.len(),
            Column::U64(v) => v.len(),
            Column::F32(v) => v.len(),
            Column::F64(v) => v.len(),
        }
    }

    /// The scalar type of the values (a one-byte column is `I8` or `U8`; bool and char
    /// fields are stored as `I8`).
    pub fn scalar_type(&self) -> ScalarType {
        match self {
            Column::I8(_) => ScalarType::I8,
            Column::U8(_) => ScalarType::U8,
            Column::I16(_) => ScalarType::I16,
            Column::U16(_) => ScalarType::U16,
            Column::I32(_) => ScalarType::I32,
            Column::U32(_) => ScalarType::U32,
            Column::I64(_) => ScalarType::I64,
            Column::U64(_) => ScalarType::U64,
            Column::F32(_) => ScalarType::F32,
            Column::F64(_) => ScalarType::F64,
        }
    }

    /// Whether the column holds no value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` as f64 (64-bit integers above 2^53 round).
    pub fn get_f64(&self, i: usize) -> Option<f64> {
        Some(match self {
            Column::I8(v) => *v.get(i)? as f64,
            Column::U8(v) => *v.get(i)? as f64,
            Column::I16(v) => *v.get(i)? as f64,
            Column::U16(v) => *v.get(i)? as f64,
            Column::I32(v) => *v.get(i)? as f64,
            Column::U32(v) => *v.get(i)? as f64,
            Column::I64(v) => *v.get(i)? as f64,
            Column::U64(v) => *v.get(i)? as f64,
            Column::F32(v) => *v.get(i)? as f64,
            Column::F64(v) => *v.get(i)?,
        })
    }
}

/// A field of a topic: its flattened name (`gyro_rad[0]`, `esc[1].esc_rpm`) and type.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldInfo {
    pub name: String,
    pub ty: ScalarType,
    /// Byte offset inside the record.
    pub offset: usize,
}

/// One topic instance: its layout, its decoded columns and its record times.
#[derive(Debug, Clone, PartialEq)]
pub struct Topic {
    pub name: String,
    /// Instance number of a multi-instance topic (ULog `multi_id`), 0 otherwise.
    pub instance: u32,
    /// Every field of the record layout, in record order (decoded or not).
    pub fields: Vec<FieldInfo>,
    /// The decoded columns, as (field name, column), in record order.
    pub columns: Vec<(String, Column)>,
    /// Number of records (the same for every decoded column).
    pub n_records: usize,
    /// Whether the topic was selected for decoding (an unselected topic has layout and count only).
    pub decoded: bool,
}

impl Topic {
    /// The decoded column named `field`.
    pub fn column(&self, field: &str) -> Option<&Column> {
        self.columns.iter().find(|(n, _)| n == field).map(|(_, c)| c)
    }
}

/// A typed value of an info message or a parameter.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Int(i64),
    UInt(u64),
    Float(f64),
    Bool(bool),
    Str(String),
    /// Raw bytes of a type without a scalar meaning (arrays other than `char[N]`, one `char`).
    Bytes(Vec<u8>),
}

/// A line of logged text (ULog 'L' and tagged 'C').
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedMessage {
    /// Microseconds since boot.
    pub timestamp: u64,
    /// The raw level byte (PX4 writes ASCII '0' emergency ... '7' debug).
    pub level: u8,
    /// The tag of a tagged message.
    pub tag: Option<u16>,
    pub text: String,
}

/// A logger dropout: `duration_ms` of data lost after `timestamp` (the newest data time seen).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dropout {
    pub timestamp: u64,
    pub duration_ms: u16,
}

/// A byte range the reader did not decode, with the reason.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    pub start: u64,
    pub end: u64,
    pub reason: String,
}

/// A parameter change logged during the flight.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamChange {
    pub timestamp: u64,
    pub name: String,
    pub value: Value,
}

/// A decoded log of any format.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Log {
    pub format: Option<Format>,
    /// Format version from the header (ULog file version).
    pub version: u32,
    /// Time of the header (ULog: microseconds since boot).
    pub start_timestamp: u64,
    /// Newest record time seen (microseconds since boot).
    pub last_timestamp: u64,
    pub topics: Vec<Topic>,
    /// Parameters as first logged, in file order.
    pub parameters: Vec<(String, Value)>,
    /// Default parameters: (bit set of default kinds, name, value); ULog bit 0 system, bit 1 current setup.
    pub default_parameters: Vec<(u8, String, Value)>,
    pub changed_parameters: Vec<ParamChange>,
    /// Info messages (key, value), a later value for the same key replaces the earlier one.
    pub info: Vec<(String, Value)>,
    /// Multi-part info messages: key -> list of lists of parts.
    pub info_multiple: Vec<(String, Vec<Vec<Value>>)>,
    pub messages: Vec<LoggedMessage>,
    pub dropouts: Vec<Dropout>,
    /// Byte ranges not decoded, in file order, with the reason.
    pub skipped: Vec<Skipped>,
    /// False when the file is truncated or damaged (some bytes skipped).
    pub complete: bool,
    /// Number of synchronisation messages seen.
    pub n_sync: usize,
    /// Size of the input in bytes.
    pub n_bytes: u64,
    /// Text fields (DataFlash `n`, `N`, `Z`), one value per record, beside the numeric columns.
    pub text_columns: Vec<TextColumn>,
    /// Units and multipliers the log declares for its fields (DataFlash FMTU/UNIT/MULT).
    pub units: Vec<FieldUnit>,
}

/// The values of one text field of a topic, one per record.
#[derive(Debug, Clone, PartialEq)]
pub struct TextColumn {
    pub topic: String,
    pub instance: u32,
    pub field: String,
    pub values: Vec<String>,
}

/// The unit and multiplier a log declares for a field: the physical value is the stored value
/// times `multiplier` in `unit` (None: not declared).
#[derive(Debug, Clone, PartialEq)]
pub struct FieldUnit {
    pub topic: String,
    pub field: String,
    pub unit: Option<String>,
    pub multiplier: Option<f64>,
}

impl Log {
    /// Topic `name`, instance `instance`.
    pub fn topic(&self, name: &str, instance: u32) -> Option<&Topic> {
        self.topics.iter().find(|t| t.name == name && t.instance == instance)
    }
}

/// A reader of one format.
pub trait LogReader {
    /// The format this reader decodes.
    fn format(&self) -> Format;
    /// Decodes `bytes` (the whole file) with `selection`.
    fn read(&self, bytes: &[u8], selection: &Selection) -> Result<Log>;
}

/// The reader of `format` (every recognised format has one).
pub fn reader_for(format: Format) -> Result<Box<dyn LogReader>> {
    Ok(match format {
        Format::Ulog => Box::new(ulog::UlogReader),
        Format::Blackbox => Box::new(blackbox::BlackboxReader),
        Format::DataFlashBinary => Box::new(dataflash::DataFlashReader),
        Format::DataFlashText => Box::new(dataflash::DataFlashTextReader),
    })
}

/// Recognises the format of `bytes` and decodes them.
pub fn read(bytes: &[u8], selection: &Selection) -> Result<Log> {
    match detect(bytes) {
        Some(f) => reader_for(f)?.read(bytes, selection),
        None => Err(Error::LogFormat {
            reason: format!(
                "not a flight log: expected a PX4 ULog (magic 55 4c 4f 67 01 12 35, \"ULog\"), an ArduPilot DataFlash or a Betaflight blackbox file, found {}",
                describe_bytes(bytes)
            ),
            offset: 0,
        }),
    }
}

// -- Betaflight: several logs per file --

/// Number of logs in `bytes`: the count of blackbox logs for a blackbox file, 1 for the other
/// formats (one log per file), an [`Error::LogFormat`] for bytes that are not a log.
pub fn log_count(bytes: &[u8]) -> Result<usize> {
    match detect(bytes) {
        Some(Format::Blackbox) => Ok(blackbox::count_logs(bytes).max(1)),
        Some(_) => Ok(1),
        None => read(bytes, &Selection::all()).map(|_| 1),
    }
}

/// Decodes log `index` (0-based) of `bytes`: for a blackbox file the `index`-th log; the other
/// formats hold one log, so only index 0 is valid.
pub fn read_log(bytes: &[u8], selection: &Selection, index: usize) -> Result<Log> {
    match detect(bytes) {
        Some(Format::Blackbox) => blackbox::read_index(bytes, selection, index),
        _ if index == 0 => read(bytes, selection),
        _ => Err(Error::invalid("index", index, "0: this format holds one log per file")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_each_format_from_its_first_bytes() {
        assert_eq!(detect(b"ULog\x01\x12\x35\x01"), Some(Format::Ulog));
        assert_eq!(detect(&[0xA3, 0x95, 0x80, 0x80, 89]), Some(Format::DataFlashBinary));
        assert_eq!(detect(b"1\r\n\r\nArduCopter V3.1\r\nFMT, 128, 89, FMT, BBnNZ"), Some(Format::DataFlashText));
        assert_eq!(detect(b"H Product:Blackbox flight data recorder by Nicholas Sherlock\n"), Some(Format::Blackbox));
        assert_eq!(detect(b"time,gyro\n0,1\n"), None);
        assert_eq!(detect(b""), None);
    }

    #[test]
    fn unknown_bytes_name_the_expected_format_and_what_was_found() {
        let e = read(b"time,gyro\n", &Selection::all()).unwrap_err();
        let s = e.to_string();
        assert!(s.contains("PX4 ULog") && s.contains("74 69 6d 65") && s.contains("time,gyro"), "{s}");
        // Every recognised format has a reader: a blackbox file cut after its first header line
        // is read as a damaged log with no frames, not refused.
        let log = read(b"H Product:Blackbox flight data recorder by Nicholas Sherlock\n", &Selection::all()).unwrap();
        assert!(!log.complete && log.topics.iter().all(|t| t.name != "main"));
    }
}
