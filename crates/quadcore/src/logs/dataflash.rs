//! ArduPilot DataFlash readers: the binary `.bin` form and the text `.log` form.
//!
//! Binary: a stream of messages `0xA3 0x95 id payload`, little-endian, where the length of
//! each message (header included) and the layout of its payload come from an earlier FMT
//! message (id 128, 89 bytes: `Type u8, Length u8, Name char[4], Format char[16], Columns
//! char[64]`). FMT defines itself; the file starts with it. FMTU (`FmtType`, `UnitIds`,
//! `MultIds`), UNIT (`Id`, `Label`) and MULT (`Id`, `Mult`) give each field a unit and a
//! multiplier; they are reported as metadata ([`super::Log::units`]), not applied to the
//! values. The type letters and how they are decoded:
//!
//! | letter | stored | column |
//! |---|---|---|
//! | `b` `B` `h` `H` `i` `I` `q` `Q` | int8 .. uint64 | the same integer type |
//! | `M` (flight mode) | uint8 | uint8 |
//! | `f` `d` | float32, float64 | the same |
//! | `g` | float16 | float32 |
//! | `c` `C` `e` `E` | int16, uint16, int32, uint32 in hundredths | float64 = stored / 100 (centidegrees -> degrees, cm -> m, ...) |
//! | `L` | int32 in 1e-7 degrees (latitude, longitude) | float64 = stored / 1e7, degrees |
//! | `n` `N` `Z` | char\[4\], char\[16\], char\[64\] | text (up to the first NUL; UTF-8, else Latin-1) |
//! | `a` | int16\[32\] | 32 int16 columns `name[0]` .. `name[31]` |
//!
//! The conversions are those of pymavlink's DFReader, so values agree with it exactly.
//!
//! Every message type is a topic (instance 0) with the field names of its FMT; multi-instance
//! sensors (IMU, GPS, BARO, ...) keep their instance in their own field (`I` or `Instance`).
//! Each topic also gets `timestamp` (uint64, microseconds): the record's `TimeUS`, or `TimeMS`
//! x 1000, or `Time` x 1000 (the oldest firmware, whose GPS record holds the only clock); a
//! record without a time field takes the newest time of an earlier record (the log's clock),
//! and records before the first clocked record take the first clock value. The log's
//! `start_timestamp` / `last_timestamp` are the first and the newest clock value.
//! PARM records fill `parameters` (first value of each name; later different values are
//! `changed_parameters`), MSG records `messages` (level 0: DataFlash has none), and the
//! firmware banner (`ArduCopter V4.3.2 (1a2b3c4d)`), the VER record and the text banner lines
//! fill `info`.
//!
//! Damage: bytes that do not start a known message are skipped up to the next position that
//! holds a known header followed by another known header (or the end of the file), and the
//! range is reported; a message cut by the end of the file ends the read with `complete =
//! false`. A FMT that does not parse is skipped and reported. Lengths come from FMT messages
//! (at most 255 bytes), so no size read from the file allocates more than the file holds.
//!
//! Text: lines `NAME, v1, v2, ...`; `FMT, type, length, name, format, labels...` lines define
//! the records; the lines before the first FMT are the banner (firmware, free RAM, board). A
//! record whose field count or values do not fit its FMT is skipped and reported. Fields are
//! split at commas and trimmed of ASCII whitespace; a line that is not valid UTF-8 is read with
//! U+FFFD in place of its invalid bytes. Numbers are
//! decoded as float64 (integer letters keep their integer type); flight modes (`M`), which
//! text logs print by name, are text. The GPS record
//! of old firmware that has a fix but no GPS week (pymavlink's text reader fails on it) is read
//! and flagged (a report entry that does not make the log incomplete).

use std::collections::HashMap;
use std::rc::Rc;

use super::{
    describe_bytes, Column, FieldInfo, FieldUnit, Format, Log, LogReader, LoggedMessage, ParamChange, ScalarType, Selection, Skipped,
    TextColumn, Topic, Value,
};
use crate::error::{Error, Result};

/// The two bytes every binary message starts with.
pub const HEAD: [u8; 2] = [0xA3, 0x95];
/// Message id of FMT.
pub const FMT_ID: u8 = 0x80;
/// Length of a FMT message, header included.
pub const FMT_LEN: usize = 89;
/// Most fields of a message (the format string is char\[16\]).
pub const MAX_FIELDS: usize = 16;
/// Longest label list (char\[64\]).
pub const MAX_LABELS: usize = 64;

/// Reader of binary DataFlash files.
pub struct DataFlashReader;
/// Reader of text DataFlash files.
pub struct DataFlashTextReader;

impl LogReader for DataFlashReader {
    fn format(&self) -> Format {
        Format::DataFlashBinary
    }
    fn read(&self, bytes: &[u8], selection: &Selection) -> Result<Log> {
        read_binary(bytes, selection)
    }
}

impl LogReader for DataFlashTextReader {
    fn format(&self) -> Format {
        Format::DataFlashText
    }
    fn read(&self, bytes: &[u8], selection: &Selection) -> Result<Log> {
        read_text(bytes, selection)
    }
}

/// How a type letter is stored and decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    /// An integer or float stored as is.
    Plain(ScalarType),
    /// An integer scaled by `1 / divisor` into a float64.
    Scaled(ScalarType, f64),
    /// IEEE half precision.
    Half,
    /// A NUL-padded text of this many bytes.
    Text(usize),
    /// 32 int16 values.
    Array16,
}

impl Kind {
    /// Bytes the letter takes in a record.
    pub fn size(self) -> usize {
        match self {
            Kind::Plain(t) | Kind::Scaled(t, _) => t.size(),
            Kind::Half => 2,
            Kind::Text(n) => n,
            Kind::Array16 => 64,
        }
    }
}

/// The storage of DataFlash type letter `c`, or None for a letter DataFlash does not define.
pub fn kind(c: u8) -> Option<Kind> {
    use ScalarType::*;
    Some(match c {
        b'b' => Kind::Plain(I8),
        b'B' | b'M' => Kind::Plain(U8),
        b'h' => Kind::Plain(I16),
        b'H' => Kind::Plain(U16),
        b'i' => Kind::Plain(I32),
        b'I' => Kind::Plain(U32),
        b'q' => Kind::Plain(I64),
        b'Q' => Kind::Plain(U64),
        b'f' => Kind::Plain(F32),
        b'd' => Kind::Plain(F64),
        b'g' => Kind::Half,
        b'n' => Kind::Text(4),
        b'N' => Kind::Text(16),
        b'Z' => Kind::Text(64),
        b'a' => Kind::Array16,
        b'c' => Kind::Scaled(I16, 100.0),
        b'C' => Kind::Scaled(U16, 100.0),
        b'e' => Kind::Scaled(I32, 100.0),
        b'E' => Kind::Scaled(U32, 100.0),
        b'L' => Kind::Scaled(I32, 1e7),
        _ => return None,
    })
}

/// Where a record's time comes from: byte offset, stored type, microseconds per unit.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TimeSrc {
    field: usize,
    offset: usize,
    ty: ScalarType,
    scale: u64,
}

/// A message definition from a FMT.
#[derive(Debug, Clone, PartialEq)]
pub struct Def {
    pub name: String,
    /// Length of the message in bytes, header included.
    pub len: usize,
    pub format: String,
    pub labels: Vec<String>,
    kinds: Vec<Kind>,
    /// Byte offset of each field inside the payload.
    offsets: Vec<usize>,
    time: Option<TimeSrc>,
    /// The flattened fields (arrays expanded), with the column type.
    flat: Vec<FieldInfo>,
}

impl Def {
    /// Parses a definition; `len` (header included) must match the format's size when `check_len`.
    pub fn new(name: &str, len: usize, format: &str, labels: &str, check_len: bool) -> std::result::Result<Def, String> {
        if name.is_empty() || !name.bytes().all(|c| c.is_ascii_graphic()) {
            return Err(format!("message name {name:?} is not 1 to 4 printable characters"));
        }
        if format.len() > MAX_FIELDS {
            return Err(format!("format {format:?} of {name} has more than {MAX_FIELDS} letters"));
        }
        let labels: Vec<String> =
            if labels.trim().is_empty() { Vec::new() } else { labels.split(',').map(|s| s.trim().to_string()).collect() };
        if labels.len() != format.len() {
            return Err(format!("{name}: format {format:?} has {} letters but {} labels are given", format.len(), labels.len()));
        }
        let mut kinds = Vec::with_capacity(format.len());
        let mut offsets = Vec::with_capacity(format.len());
        let mut flat = Vec::new();
        let mut off = 0usize;
        let mut time = None;
        for (i, c) in format.bytes().enumerate() {
            let k = kind(c).ok_or_else(|| format!("{name}: unknown type letter {:?} in format {format:?}", c as char))?;
            let label = &labels[i];
            if label.is_empty() || label == "timestamp" || labels[..i].contains(label) {
                return Err(format!("{name}: label {label:?} is empty, reserved or repeated"));
            }
            match k {
                Kind::Plain(t) => flat.push(FieldInfo { name: label.clone(), ty: t, offset: off }),
                Kind::Scaled(..) => flat.push(FieldInfo { name: label.clone(), ty: ScalarType::F64, offset: off }),
                Kind::Half => flat.push(FieldInfo { name: label.clone(), ty: ScalarType::F32, offset: off }),
                Kind::Text(_) => flat.push(FieldInfo { name: label.clone(), ty: ScalarType::Char, offset: off }),
                Kind::Array16 => {
                    for j in 0..32 {
                        flat.push(FieldInfo { name: format!("{label}[{j}]"), ty: ScalarType::I16, offset: off + 2 * j });
                    }
                }
            }
            if let Kind::Plain(t) = k {
                let int = !matches!(t, ScalarType::F32 | ScalarType::F64);
                let scale = match label.as_str() {
                    "TimeUS" => Some(1),
                    "TimeMS" | "Time" => Some(1000),
                    _ => None,
                };
                if let (true, Some(scale)) = (int, scale) {
                    // TimeUS wins over a millisecond field of the same record.
                    if time.is_none() || scale == 1 {
                        time = Some(TimeSrc { field: i, offset: off, ty: t, scale });
                    }
                }
            }
            kinds.push(k);
            offsets.push(off);
            off += k.size();
        }
        if check_len && off + 3 != len {
            return Err(format!("{name}: format {format:?} needs {} bytes with the header, the FMT says {len}", off + 3));
        }
        Ok(Def { name: name.to_string(), len, format: format.to_string(), labels, kinds, offsets, time, flat })
    }

    fn fmt_def() -> Def {
        Def::new("FMT", FMT_LEN, "BBnNZ", "Type,Length,Name,Format,Columns", true).expect("the FMT definition is valid")
    }

    fn index(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }
}

/// Text of a NUL-padded field: up to the first NUL, UTF-8, else Latin-1 (as pymavlink).
pub fn text_of(b: &[u8]) -> String {
    let b = &b[..b.iter().position(|&c| c == 0).unwrap_or(b.len())];
    match std::str::from_utf8(b) {
        Ok(s) => s.to_string(),
        Err(_) => b.iter().map(|&c| c as char).collect(),
    }
}

/// IEEE 754 binary16 to f32.
pub fn half_to_f32(h: u16) -> f32 {
    let s = ((h >> 15) as u32) << 31;
    let e = ((h >> 10) & 0x1f) as u32;
    let m = (h & 0x3ff) as u32;
    let bits = if e == 0 {
        if m == 0 {
            s
        } else {
            // Subnormal: m * 2^-24.
            return f32::from_bits(s) + (if s != 0 { -1.0 } else { 1.0 }) * (m as f32) * 2f32.powi(-24);
        }
    } else if e == 31 {
        s | 0x7f80_0000 | (m << 13)
    } else {
        s | ((e + 112) << 23) | (m << 13)
    };
    f32::from_bits(bits)
}

fn int_at(b: &[u8], ty: ScalarType) -> i128 {
    match ty {
        ScalarType::I8 => b[0] as i8 as i128,
        ScalarType::U8 | ScalarType::Bool | ScalarType::Char => b[0] as i128,
        ScalarType::I16 => i16::from_le_bytes([b[0], b[1]]) as i128,
        ScalarType::U16 => u16::from_le_bytes([b[0], b[1]]) as i128,
        ScalarType::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as i128,
        ScalarType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as i128,
        ScalarType::I64 => i64::from_le_bytes(b[..8].try_into().unwrap_or([0; 8])) as i128,
        ScalarType::U64 => u64::from_le_bytes(b[..8].try_into().unwrap_or([0; 8])) as i128,
        ScalarType::F32 | ScalarType::F64 => 0,
    }
}

/// The value of field `i` of a record as a [`Value`] (metadata messages).
fn value_at(def: &Def, p: &[u8], i: usize) -> Value {
    let o = def.offsets[i];
    match def.kinds[i] {
        Kind::Plain(ScalarType::F32) => Value::Float(f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]) as f64),
        Kind::Plain(ScalarType::F64) => Value::Float(f64::from_le_bytes(p[o..o + 8].try_into().unwrap_or([0; 8]))),
        Kind::Plain(ScalarType::U64) => Value::UInt(u64::from_le_bytes(p[o..o + 8].try_into().unwrap_or([0; 8]))),
        Kind::Plain(t) => Value::Int(int_at(&p[o..], t) as i64),
        Kind::Scaled(t, d) => Value::Float(int_at(&p[o..], t) as f64 / d),
        Kind::Half => Value::Float(half_to_f32(u16::from_le_bytes([p[o], p[o + 1]])) as f64),
        Kind::Text(n) => Value::Str(text_of(&p[o..o + n])),
        Kind::Array16 => Value::Bytes(p[o..o + 64].to_vec()),
    }
}

/// Firmware banner `Vehicle Vx.y.z[-type] (hash)` -> (vehicle, version, hash).
fn firmware(s: &str) -> Option<(String, String, Option<String>)> {
    let s = s.trim();
    let mut it = s.split_whitespace();
    let vehicle = it.next()?;
    if !(vehicle.starts_with("Ardu") || vehicle.starts_with("APM:") || vehicle == "Blimp" || vehicle == "AntennaTracker") {
        return None;
    }
    let ver = it.next()?;
    if !ver.starts_with('V') || !ver[1..].starts_with(|c: char| c.is_ascii_digit()) {
        return None;
    }
    let hash = it.next().and_then(|h| h.strip_prefix('(')).and_then(|h| h.strip_suffix(')')).map(|h| h.to_string());
    Some((vehicle.trim_start_matches("APM:").to_string(), ver.to_string(), hash))
}

/// State shared by the binary and text readers: topics, parameters, info, the clock.
struct Common<'a> {
    sel: &'a Selection,
    log: Log,
    damaged: bool,
    clock: Option<u64>,
    first_clock: Option<u64>,
    info_idx: HashMap<String, usize>,
    params: HashMap<String, usize>,
    /// FMTU: message type id -> (unit ids, multiplier ids); UNIT and MULT tables.
    fmtu: Vec<(u8, String, String)>,
    unit_ids: HashMap<char, String>,
    mult_ids: HashMap<char, f64>,
}

/// Sentinel of a record time not yet known (a record before the first clocked record).
const NO_CLOCK: u64 = u64::MAX;

impl<'a> Common<'a> {
    fn new(sel: &'a Selection, format: Format, n: usize) -> Self {
        Common {
            sel,
            log: Log { format: Some(format), n_bytes: n as u64, complete: true, ..Log::default() },
            damaged: false,
            clock: None,
            first_clock: None,
            info_idx: HashMap::new(),
            params: HashMap::new(),
            fmtu: Vec::new(),
            unit_ids: HashMap::new(),
            mult_ids: HashMap::new(),
        }
    }

    fn skip(&mut self, start: usize, end: usize, reason: String, damage: bool) {
        if damage {
            self.damaged = true;
        }
        if let Some(last) = self.log.skipped.last_mut() {
            if last.end == start as u64 && last.reason == reason {
                last.end = end as u64;
                return;
            }
        }
        self.log.skipped.push(Skipped { start: start as u64, end: end as u64, reason });
    }

    fn add_info(&mut self, key: &str, v: Value) {
        match self.info_idx.get(key) {
            Some(&i) => self.log.info[i].1 = v,
            None => {
                self.info_idx.insert(key.to_string(), self.log.info.len());
                self.log.info.push((key.to_string(), v));
            }
        }
    }

    /// Records a time of the log's clock.
    fn tick(&mut self, t: u64) {
        self.clock = Some(t);
        if self.first_clock.is_none() {
            self.first_clock = Some(t);
            self.log.start_timestamp = t;
        }
        if t > self.log.last_timestamp {
            self.log.last_timestamp = t;
        }
    }

    fn now(&self) -> u64 {
        self.clock.unwrap_or(NO_CLOCK)
    }

    fn banner(&mut self, s: &str) {
        if let Some((vehicle, ver, hash)) = firmware(s) {
            self.add_info("firmware", Value::Str(s.trim().to_string()));
            self.add_info("vehicle", Value::Str(vehicle));
            self.add_info("firmware_version", Value::Str(ver));
            if let Some(h) = hash {
                self.add_info("firmware_hash", Value::Str(h));
            }
        }
    }

    fn param(&mut self, name: String, v: f64) {
        match self.params.get(&name) {
            None => {
                self.params.insert(name.clone(), self.log.parameters.len());
                self.log.parameters.push((name, Value::Float(v)));
            }
            Some(&i) => {
                let last = self.log.changed_parameters.iter().rev().find(|c| c.name == name).map(|c| &c.value);
                let prev = last.unwrap_or(&self.log.parameters[i].1);
                if prev != &Value::Float(v) {
                    let ts = self.clock.unwrap_or(0);
                    self.log.changed_parameters.push(ParamChange { timestamp: ts, name, value: Value::Float(v) });
                }
            }
        }
    }

    fn message(&mut self, ts: u64, text: String) {
        self.banner(&text);
        self.log.messages.push(LoggedMessage { timestamp: ts, level: 0, tag: None, text });
    }

    /// The FMTU declarations resolved against UNIT and MULT, for the defined messages.
    fn resolve_units(&mut self, defs: &[(u8, Rc<Def>)]) {
        let mut out = Vec::new();
        for (id, units, mults) in &self.fmtu {
            let Some((_, d)) = defs.iter().find(|(i, _)| i == id) else { continue };
            for (k, label) in d.labels.iter().enumerate() {
                let u = units.chars().nth(k).filter(|&c| c != '-').and_then(|c| self.unit_ids.get(&c).cloned());
                let m = mults.chars().nth(k).filter(|&c| c != '-' && c != '?').and_then(|c| self.mult_ids.get(&c).copied());
                if u.is_some() || m.is_some() {
                    out.push(FieldUnit { topic: d.name.clone(), field: label.clone(), unit: u, multiplier: m });
                }
            }
        }
        self.log.units = out;
    }

    /// The metadata carried by a record of `def` with payload `p` (binary only).
    fn meta(&mut self, def: &Def, p: &[u8], ts: u64) {
        match def.name.as_str() {
            "PARM" => {
                if let (Some(n), Some(v)) = (def.index("Name"), def.index("Value")) {
                    if let (Value::Str(name), Value::Float(x)) = (value_at(def, p, n), value_at(def, p, v)) {
                        self.param(name, x);
                    }
                }
            }
            "MSG" => {
                if let Some(m) = def.index("Message") {
                    if let Value::Str(s) = value_at(def, p, m) {
                        self.message(if ts == NO_CLOCK { 0 } else { ts }, s);
                    }
                }
            }
            "VER" => {
                for i in 0..def.labels.len() {
                    if def.labels[i] != "TimeUS" {
                        let key = format!("VER.{}", def.labels[i]);
                        self.add_info(&key, value_at(def, p, i));
                    }
                }
                if let Some(i) = def.index("FWS") {
                    if let Value::Str(s) = value_at(def, p, i) {
                        self.banner(&s);
                    }
                }
            }
            "UNIT" => {
                if let (Some(i), Some(l)) = (def.index("Id"), def.index("Label")) {
                    if let (Value::Int(c), Value::Str(s)) = (value_at(def, p, i), value_at(def, p, l)) {
                        self.unit_ids.insert((c as u8) as char, s);
                    }
                }
            }
            "MULT" => {
                if let (Some(i), Some(m)) = (def.index("Id"), def.index("Mult")) {
                    if let (Value::Int(c), Value::Float(x)) = (value_at(def, p, i), value_at(def, p, m)) {
                        self.mult_ids.insert((c as u8) as char, x);
                    }
                }
            }
            "FMTU" => {
                if let (Some(t), Some(u), Some(m)) = (def.index("FmtType"), def.index("UnitIds"), def.index("MultIds")) {
                    if let (Value::Int(t), Value::Str(u), Value::Str(m)) = (value_at(def, p, t), value_at(def, p, u), value_at(def, p, m)) {
                        self.fmtu.retain(|x| x.0 != t as u8);
                        self.fmtu.push((t as u8, u, m));
                    }
                }
            }
            _ => {}
        }
    }

    /// Checks the field selection against the layouts of the topics present.
    fn check_fields(&self, name: &str, def: &Def) -> Result<()> {
        if let Some(w) = self.sel.fields.get(name) {
            for f in w {
                if f != "timestamp" && !def.flat.iter().any(|x| &x.name == f) {
                    let names: Vec<&str> = def.flat.iter().map(|x| x.name.as_str()).take(40).collect();
                    return Err(Error::invalid("fields", format!("{name}.{f}"), &format!("a field of {name}: {}", names.join(", "))));
                }
            }
        }
        Ok(())
    }

    fn wants_field(&self, topic: &str, field: &str) -> bool {
        match self.sel.fields.get(topic) {
            None => true,
            Some(w) => w.iter().any(|x| x == field),
        }
    }

    fn finish(&mut self, mut topics: Vec<Topic>) {
        let first = self.first_clock.unwrap_or(0);
        for t in &mut topics {
            if let Some((_, Column::U64(ts))) = t.columns.first_mut() {
                for v in ts.iter_mut().filter(|v| **v == NO_CLOCK) {
                    *v = first;
                }
            }
        }
        topics.sort_by(|a, b| a.name.cmp(&b.name));
        let names: Vec<String> = topics.iter().map(|t| t.name.clone()).collect();
        self.log.text_columns.sort_by_key(|c| names.iter().position(|n| n == &c.topic));
        self.log.topics = topics;
        self.log.complete = !self.damaged;
    }
}

// -- binary ------------------------------------------------------------------------------

struct BinTopic {
    id: u8,
    def: Rc<Def>,
    selected: bool,
    /// Payload offsets of the records (selected topics only).
    records: Vec<usize>,
    times: Vec<u64>,
    count: usize,
}

fn time_of(def: &Def, p: &[u8]) -> Option<u64> {
    let t = def.time?;
    let v = int_at(&p[t.offset..], t.ty);
    if v < 0 {
        return None;
    }
    u64::try_from(v).ok()?.checked_mul(t.scale)
}

struct Bin<'a> {
    b: &'a [u8],
    c: Common<'a>,
    /// id -> topic index (u16::MAX: undefined).
    ids: [u16; 256],
    topics: Vec<BinTopic>,
    by_name: HashMap<String, usize>,
    /// A field selection naming a field that a message of the log does not have.
    sel_err: Option<Error>,
}

const UNDEF: u16 = u16::MAX;

impl<'a> Bin<'a> {
    fn len_of(&self, id: u8) -> Option<usize> {
        let t = self.ids[id as usize];
        (t != UNDEF).then(|| self.topics[t as usize].def.len)
    }

    /// The length of a known message header at `q`, or None.
    fn header(&self, q: usize) -> Option<usize> {
        if q + 3 > self.b.len() || self.b[q] != HEAD[0] || self.b[q + 1] != HEAD[1] {
            return None;
        }
        self.len_of(self.b[q + 2])
    }

    /// The next position after `from` with a known header followed by another (or by the end).
    fn resync(&self, from: usize) -> usize {
        let n = self.b.len();
        let mut q = from;
        while q < n {
            match self.b[q..].iter().position(|&x| x == HEAD[0]) {
                None => return n,
                Some(k) => q += k,
            }
            if let Some(l) = self.header(q) {
                let nx = q + l;
                if nx == n || (nx < n && nx + 3 > n) || (nx < n && self.header(nx).is_some()) {
                    return q;
                }
            }
            q += 1;
        }
        n
    }

    fn define(&mut self, p: &[u8]) -> std::result::Result<(), String> {
        let fd = &self.topics[self.ids[FMT_ID as usize] as usize].def;
        let (Value::Int(ty), Value::Int(len), Value::Str(name), Value::Str(format), Value::Str(labels)) =
            (value_at(fd, p, 0), value_at(fd, p, 1), value_at(fd, p, 2), value_at(fd, p, 3), value_at(fd, p, 4))
        else {
            return Err("FMT fields of unexpected types".into());
        };
        let def = Def::new(&name, len as usize, &format, &labels, true)?;
        let id = ty as u8;
        if id == FMT_ID {
            // The FMT of FMT: its layout is fixed (whatever its labels say).
            return if def.format == "BBnNZ" && def.len == FMT_LEN { Ok(()) } else { Err("a FMT that redefines FMT differently".into()) };
        }
        if let Some(&ti) = self.by_name.get(&def.name) {
            let old = &self.topics[ti].def;
            if old.format != def.format || old.labels != def.labels {
                return Err(format!("{} redefined with another layout ({} -> {})", def.name, old.format, def.format));
            }
            self.topics[ti].id = id;
            self.ids[id as usize] = ti as u16;
            return Ok(());
        }
        if let Err(e) = self.c.check_fields(&def.name, &def) {
            self.sel_err.get_or_insert(e);
        }
        let selected = self.c.sel.wants_topic(&def.name);
        self.by_name.insert(def.name.clone(), self.topics.len());
        self.ids[id as usize] = self.topics.len() as u16;
        self.topics.push(BinTopic { id, def: Rc::new(def), selected, records: Vec::new(), times: Vec::new(), count: 0 });
        Ok(())
    }

    fn run(&mut self) {
        let b = self.b;
        let n = b.len();
        let mut pos = 0usize;
        while pos < n {
            let Some(l) = self.header(pos) else {
                if pos + 3 > n && b[pos..].iter().zip(HEAD.iter()).all(|(x, y)| x == y) {
                    self.c.skip(pos, n, format!("message header cut by the end of the file ({} of 3 bytes)", n - pos), true);
                    break;
                }
                let q = self.resync(pos + 1);
                let what = if pos + 2 <= n && b[pos..pos + 2] == HEAD {
                    format!("a message of undefined type {}", b.get(pos + 2).copied().unwrap_or(0))
                } else {
                    "no message header (0xA3 0x95)".to_string()
                };
                self.c.skip(pos, q, format!("unreadable bytes ({what}); reading resumed at the next valid message"), true);
                pos = q;
                continue;
            };
            if pos + l > n {
                self.c.skip(pos, n, format!("message cut by the end of the file ({l} bytes needed, {} present)", n - pos), true);
                break;
            }
            let id = b[pos + 2];
            let ti = self.ids[id as usize] as usize;
            let p = &b[pos + 3..pos + l];
            if id == FMT_ID {
                if let Err(e) = self.define(p) {
                    self.c.skip(pos, pos + l, format!("FMT message skipped: {e}"), true);
                    pos += l;
                    continue;
                }
            }
            let def = self.topics[ti].def.clone();
            let own = time_of(&def, p);
            if let Some(t) = own {
                self.c.tick(t);
            }
            let ts = own.unwrap_or(self.c.now());
            if matches!(def.name.as_str(), "PARM" | "MSG" | "VER" | "UNIT" | "MULT" | "FMTU") {
                self.c.meta(&def, p, ts);
            }
            let t = &mut self.topics[ti];
            t.count += 1;
            if t.selected {
                t.records.push(pos + 3);
                t.times.push(ts);
            }
            pos += l;
        }
    }

    fn columns(&mut self) -> Vec<Topic> {
        let b = self.b;
        let mut out = Vec::new();
        for t in &self.topics {
            if t.count == 0 {
                continue;
            }
            let d = &t.def;
            let mut columns = Vec::new();
            if t.selected {
                let stride = d.len - 3;
                let mut rows = Vec::with_capacity(t.records.len() * stride);
                for &r in &t.records {
                    rows.extend_from_slice(&b[r..r + stride]);
                }
                columns.push(("timestamp".to_string(), Column::U64(t.times.clone())));
                for (i, label) in d.labels.iter().enumerate() {
                    let o = d.offsets[i];
                    match d.kinds[i] {
                        Kind::Array16 => {
                            for j in 0..32 {
                                let f = format!("{label}[{j}]");
                                if self.c.wants_field(&d.name, &f) {
                                    columns.push((f, Column::I16(gather(&rows, stride, o + 2 * j, i16::from_le_bytes))));
                                }
                            }
                        }
                        _ if !self.c.wants_field(&d.name, label) => {}
                        Kind::Text(k) => {
                            let values = rows.chunks_exact(stride).map(|r| text_of(&r[o..o + k])).collect();
                            self.c.log.text_columns.push(TextColumn { topic: d.name.clone(), instance: 0, field: label.clone(), values });
                        }
                        Kind::Half => columns
                            .push((label.clone(), Column::F32(gather(&rows, stride, o, |a: [u8; 2]| half_to_f32(u16::from_le_bytes(a)))))),
                        Kind::Scaled(ty, div) => columns.push((label.clone(), Column::F64(scaled(&rows, stride, o, ty, div)))),
                        Kind::Plain(ty) => columns.push((label.clone(), plain(&rows, stride, o, ty))),
                    }
                }
            }
            let _ = t.id;
            out.push(Topic { name: d.name.clone(), instance: 0, fields: d.flat.clone(), columns, n_records: t.count, decoded: t.selected });
        }
        out
    }
}

fn gather<const N: usize, T>(rows: &[u8], stride: usize, off: usize, f: impl Fn([u8; N]) -> T) -> Vec<T> {
    rows.chunks_exact(stride)
        .map(|r| {
            let mut a = [0u8; N];
            a.copy_from_slice(&r[off..off + N]);
            f(a)
        })
        .collect()
}

fn plain(rows: &[u8], stride: usize, off: usize, ty: ScalarType) -> Column {
    match ty {
        ScalarType::I8 => Column::I8(gather::<1, _>(rows, stride, off, |a| a[0] as i8)),
        ScalarType::U8 | ScalarType::Bool | ScalarType::Char => Column::U8(gather::<1, _>(rows, stride, off, |a| a[0])),
        ScalarType::I16 => Column::I16(gather(rows, stride, off, i16::from_le_bytes)),
        ScalarType::U16 => Column::U16(gather(rows, stride, off, u16::from_le_bytes)),
        ScalarType::I32 => Column::I32(gather(rows, stride, off, i32::from_le_bytes)),
        ScalarType::U32 => Column::U32(gather(rows, stride, off, u32::from_le_bytes)),
        ScalarType::I64 => Column::I64(gather(rows, stride, off, i64::from_le_bytes)),
        ScalarType::U64 => Column::U64(gather(rows, stride, off, u64::from_le_bytes)),
        ScalarType::F32 => Column::F32(gather(rows, stride, off, f32::from_le_bytes)),
        ScalarType::F64 => Column::F64(gather(rows, stride, off, f64::from_le_bytes)),
    }
}

fn scaled(rows: &[u8], stride: usize, off: usize, ty: ScalarType, div: f64) -> Vec<f64> {
    // Division (not multiplication by 1/div) gives the value pymavlink gives, bit for bit.
    match ty {
        ScalarType::I16 => gather(rows, stride, off, |a| i16::from_le_bytes(a) as f64 / div),
        ScalarType::U16 => gather(rows, stride, off, |a| u16::from_le_bytes(a) as f64 / div),
        ScalarType::I32 => gather(rows, stride, off, |a| i32::from_le_bytes(a) as f64 / div),
        _ => gather(rows, stride, off, |a| u32::from_le_bytes(a) as f64 / div),
    }
}

/// Decodes a binary DataFlash file held in `bytes`.
///
/// Fails only when the bytes do not start with a FMT message ([`Error::LogFormat`] naming what
/// was found) or when `selection` names a field a message does not have.
pub fn read_binary(bytes: &[u8], selection: &Selection) -> Result<Log> {
    if bytes.len() < 3 || bytes[..2] != HEAD || bytes[2] != FMT_ID {
        return Err(Error::LogFormat {
            reason: format!(
                "not an ArduPilot DataFlash binary log: expected a FMT message (a3 95 80) first, found {}",
                describe_bytes(bytes)
            ),
            offset: 0,
        });
    }
    let fd = Rc::new(Def::fmt_def());
    let mut ids = [UNDEF; 256];
    ids[FMT_ID as usize] = 0;
    let mut by_name = HashMap::new();
    by_name.insert("FMT".to_string(), 0usize);
    let c = Common::new(selection, Format::DataFlashBinary, bytes.len());
    let selected = c.sel.wants_topic("FMT");
    let mut r = Bin {
        b: bytes,
        c,
        ids,
        topics: vec![BinTopic { id: FMT_ID, def: fd, selected, records: Vec::new(), times: Vec::new(), count: 0 }],
        by_name,
        sel_err: None,
    };
    r.c.check_fields("FMT", &r.topics[0].def.clone())?;
    r.run();
    if let Some(e) = r.sel_err.take() {
        return Err(e);
    }
    let defs: Vec<(u8, Rc<Def>)> = r.topics.iter().map(|t| (t.id, t.def.clone())).collect();
    r.c.resolve_units(&defs);
    let topics = r.columns();
    r.c.finish(topics);
    Ok(r.c.log)
}

// -- text --------------------------------------------------------------------------------

/// A column under construction from text values.
enum Builder {
    I8(Vec<i8>),
    U8(Vec<u8>),
    I16(Vec<i16>),
    U16(Vec<u16>),
    I32(Vec<i32>),
    U32(Vec<u32>),
    I64(Vec<i64>),
    U64(Vec<u64>),
    F64(Vec<f64>),
    Text(Vec<String>),
}

impl Builder {
    fn new(k: Kind) -> Builder {
        match k {
            Kind::Plain(ScalarType::I8) => Builder::I8(Vec::new()),
            Kind::Plain(ScalarType::U8) => Builder::U8(Vec::new()),
            Kind::Plain(ScalarType::I16) | Kind::Array16 => Builder::I16(Vec::new()),
            Kind::Plain(ScalarType::U16) => Builder::U16(Vec::new()),
            Kind::Plain(ScalarType::I32) => Builder::I32(Vec::new()),
            Kind::Plain(ScalarType::U32) => Builder::U32(Vec::new()),
            Kind::Plain(ScalarType::I64) => Builder::I64(Vec::new()),
            Kind::Plain(ScalarType::U64) => Builder::U64(Vec::new()),
            Kind::Text(_) => Builder::Text(Vec::new()),
            _ => Builder::F64(Vec::new()),
        }
    }
}

/// A value of a text record, checked against its letter before any column grows. A text value
/// stays the byte range `start..end` of its line until a column or the metadata takes a copy,
/// so a record allocates nothing unless it carries selected text.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Parsed {
    Int(i128),
    Float(f64),
    Text(usize, usize),
}

/// An integer written as an optional sign and 1 to 19 decimal digits, read from its bytes; None
/// for anything else (the caller then tries [`parse_int`]). Nineteen digits never overflow a u64.
fn int_digits(s: &[u8]) -> Option<i128> {
    let (neg, d) = match s.split_first() {
        Some((b'-', r)) => (true, r),
        Some((b'+', r)) => (false, r),
        _ => (false, s),
    };
    if d.is_empty() || d.len() > 19 {
        return None;
    }
    let mut v = 0u64;
    for &c in d {
        let x = c.wrapping_sub(b'0');
        if x > 9 {
            return None;
        }
        v = v * 10 + x as u64;
    }
    Some(if neg { -(v as i128) } else { v as i128 })
}

/// Powers of ten that f64 holds exactly (10^22 is the largest).
const POW10: [f64; 23] =
    [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22];

/// A decimal written as an optional sign, digits and at most one point (no exponent), with at
/// most 19 digits whose integer m is at most 2^53; None for anything else (the caller then uses
/// the general parser). Then m and 10^k (k <= 19 fraction digits) are exact in f64, so the
/// one IEEE division m / 10^k is the correctly rounded value of the decimal: the same f64 the
/// general parser returns.
fn float_digits(s: &[u8]) -> Option<f64> {
    let (neg, d) = match s.split_first() {
        Some((b'-', r)) => (true, r),
        Some((b'+', r)) => (false, r),
        _ => (false, s),
    };
    let (mut m, mut digits, mut frac, mut point) = (0u64, 0usize, 0usize, false);
    for &c in d {
        if c == b'.' {
            if point {
                return None;
            }
            point = true;
            continue;
        }
        let x = c.wrapping_sub(b'0');
        if x > 9 || digits == 19 {
            return None;
        }
        m = m * 10 + x as u64;
        digits += 1;
        frac += point as usize;
    }
    if digits == 0 || m > 1 << 53 {
        return None;
    }
    let v = m as f64 / POW10[frac];
    Some(if neg { -v } else { v })
}

/// Position of the first byte `x` in `h`, eight bytes at a time: in `w = word ^ x...x` a byte
/// equal to `x` is zero, and `(w - 0x01..01) & !w & 0x80..80` sets the top bit of the lowest
/// zero byte (a borrow can mark only bytes above a zero byte), so the trailing zeros of a
/// little-endian word give its index.
fn find_byte(h: &[u8], x: u8) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let rep = LO * x as u64;
    let mut i = 0;
    while i + 8 <= h.len() {
        let mut word = [0u8; 8];
        word.copy_from_slice(&h[i..i + 8]);
        let w = u64::from_le_bytes(word) ^ rep;
        let t = w.wrapping_sub(LO) & !w & HI;
        if t != 0 {
            return Some(i + (t.trailing_zeros() / 8) as usize);
        }
        i += 8;
    }
    h[i..].iter().position(|&c| c == x).map(|k| i + k)
}

fn parse_int(s: &str) -> Option<i128> {
    if let Some(v) = int_digits(s.as_bytes()) {
        return Some(v);
    }
    if let Ok(v) = s.parse::<i128>() {
        return Some(v);
    }
    // Some firmware prints integers with a decimal part of zeros ("57.000000").
    let f: f64 = s.parse().ok()?;
    (f.is_finite() && f.fract() == 0.0 && f.abs() < 1.8e19).then_some(f as i128)
}

fn int_range(t: ScalarType) -> (i128, i128) {
    match t {
        ScalarType::I8 => (i8::MIN as i128, i8::MAX as i128),
        ScalarType::U8 | ScalarType::Bool | ScalarType::Char => (0, u8::MAX as i128),
        ScalarType::I16 => (i16::MIN as i128, i16::MAX as i128),
        ScalarType::U16 => (0, u16::MAX as i128),
        ScalarType::I32 => (i32::MIN as i128, i32::MAX as i128),
        ScalarType::U32 => (0, u32::MAX as i128),
        ScalarType::I64 => (i64::MIN as i128, i64::MAX as i128),
        _ => (0, u64::MAX as i128),
    }
}

/// Value `s`, which starts at byte `start` of its line, read as a field of kind `k`.
fn parse_value(k: Kind, s: &str, start: usize) -> std::result::Result<Parsed, String> {
    match k {
        Kind::Text(n) => {
            if s.len() > n {
                return Err(format!("text {:?} longer than {n} characters", s.chars().take(40).collect::<String>()));
            }
            Ok(Parsed::Text(start, start + s.len()))
        }
        Kind::Plain(t) if !matches!(t, ScalarType::F32 | ScalarType::F64) => {
            let v = parse_int(s).ok_or_else(|| format!("{s:?} is not an integer"))?;
            let (lo, hi) = int_range(t);
            if v < lo || v > hi {
                return Err(format!("{v} is outside the range {lo}..={hi} of its type"));
            }
            Ok(Parsed::Int(v))
        }
        Kind::Array16 => Err("int16[32] arrays are not written in text logs".into()),
        _ => {
            let v = match float_digits(s.as_bytes()) {
                Some(v) => v,
                None => s.parse().map_err(|_| format!("{s:?} is not a number"))?,
            };
            Ok(Parsed::Float(v))
        }
    }
}

/// Appends a checked value of `line` to its column (the integer range was checked by
/// [`parse_value`], so the casts are exact).
fn push(b: &mut Builder, v: Parsed, line: &str) {
    match (b, v) {
        (Builder::I8(c), Parsed::Int(x)) => c.push(x as i8),
        (Builder::U8(c), Parsed::Int(x)) => c.push(x as u8),
        (Builder::I16(c), Parsed::Int(x)) => c.push(x as i16),
        (Builder::U16(c), Parsed::Int(x)) => c.push(x as u16),
        (Builder::I32(c), Parsed::Int(x)) => c.push(x as i32),
        (Builder::U32(c), Parsed::Int(x)) => c.push(x as u32),
        (Builder::I64(c), Parsed::Int(x)) => c.push(x as i64),
        (Builder::U64(c), Parsed::Int(x)) => c.push(x as u64),
        (Builder::F64(c), Parsed::Float(x)) => c.push(x),
        (Builder::Text(c), Parsed::Text(a, e)) => c.push(line[a..e].to_string()),
        _ => {}
    }
}

/// What a record means besides its columns.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    Plain,
    /// PARM: the indices of its `Name` and `Value` fields.
    Param(usize, usize),
    /// MSG: the index of its `Message` field.
    Message(usize),
}

struct TextTopic {
    def: Def,
    selected: bool,
    /// For each format letter: whether its column is built.
    wanted: Vec<bool>,
    builders: Vec<Builder>,
    times: Vec<u64>,
    count: usize,
    role: Role,
    /// The `Status` field of a GPS message without a GPS week field (old firmware), whose
    /// first record with a 3D fix is flagged.
    undatable_gps: Option<usize>,
}

/// Longest flight-mode name accepted in a text log.
const MODE_TEXT: usize = 64;

/// Splits `line` at its commas into the byte ranges of its fields, each trimmed of ASCII
/// whitespace; `spans` is cleared and reused from line to line.
fn split_fields(line: &[u8], spans: &mut Vec<(usize, usize)>) {
    spans.clear();
    let mut a = 0;
    loop {
        let e = find_byte(&line[a..], b',').map_or(line.len(), |k| a + k);
        let (mut s, mut t) = (a, e);
        while s < t && line[s].is_ascii_whitespace() {
            s += 1;
        }
        while t > s && line[t - 1].is_ascii_whitespace() {
            t -= 1;
        }
        spans.push((s, t));
        if e == line.len() {
            return;
        }
        a = e + 1;
    }
}

/// Decodes a text DataFlash log held in `bytes`.
///
/// Fails only when no `FMT, ` line is found within [`super::DETECT_WINDOW`] bytes
/// ([`Error::LogFormat`]) or when `selection` names a field a message does not have.
pub fn read_text(bytes: &[u8], selection: &Selection) -> Result<Log> {
    let head = &bytes[..bytes.len().min(super::DETECT_WINDOW)];
    if !(head.starts_with(b"FMT, ") || super::find(head, b"\nFMT, ").is_some()) {
        return Err(Error::LogFormat {
            reason: format!("not an ArduPilot DataFlash text log: expected lines \"FMT, ...\", found {}", describe_bytes(bytes)),
            offset: 0,
        });
    }
    let mut c = Common::new(selection, Format::DataFlashText, bytes.len());
    let mut topics: Vec<TextTopic> = Vec::new();
    let mut by_name: HashMap<String, usize> = HashMap::new();
    let mut seen_fmt = false;
    let mut banner: Vec<String> = Vec::new();
    let mut gps_flagged = false;
    let mut n_lines = 0usize;
    let mut n_formats = 0usize;
    let mut pos = 0usize;
    let n = bytes.len();
    // Reused from line to line: the field ranges of the line and its parsed values.
    let mut spans: Vec<(usize, usize)> = Vec::with_capacity(MAX_FIELDS + 1);
    let mut vals: Vec<Parsed> = Vec::with_capacity(MAX_FIELDS);
    // The message of the previous record: logs write runs of one message, so most lines are
    // resolved by one comparison instead of a map lookup.
    let mut last: Option<usize> = None;
    while pos < n {
        let end = find_byte(&bytes[pos..], b'\n').map_or(n, |k| pos + k);
        let raw = &bytes[pos..end];
        let (start, next) = (pos, (end + 1).min(n));
        pos = end + 1;
        n_lines += 1;
        // Valid UTF-8 is read in place; only a line with invalid bytes is copied, with U+FFFD
        // in their place.
        let lossy: String;
        let line = match std::str::from_utf8(raw) {
            Ok(s) => s,
            Err(_) => {
                lossy = String::from_utf8_lossy(raw).into_owned();
                &lossy
            }
        };
        let line = line.trim_end_matches(['\r', '\0']);
        if end == n {
            // A text log ends with a line break: a last line without one was cut.
            if !line.trim_ascii().is_empty() {
                c.skip(start, n, format!("line {n_lines} cut by the end of the file (no line break)"), true);
            }
            break;
        }
        split_fields(line.as_bytes(), &mut spans);
        let name = &line[spans[0].0..spans[0].1];
        if name == "FMT" {
            seen_fmt = true;
            let f: Vec<&str> = spans.iter().map(|&(a, b)| &line[a..b]).collect();
            if f.len() < 6 {
                c.skip(start, next, format!("FMT line {n_lines} with {} fields, at least 6 needed", f.len()), true);
                continue;
            }
            let labels = f[5..].join(",");
            let parsed = f[2].parse::<usize>().map_err(|_| format!("length {:?} is not an integer", f[2])).and_then(|len| {
                if f[3] == "FMT" {
                    // The text FMT line of FMT itself omits the Columns label.
                    Ok(Def::fmt_def())
                } else {
                    Def::new(f[3], len, f[4], &labels, true)
                }
            });
            match parsed {
                Err(e) => c.skip(start, next, format!("FMT line {n_lines} skipped: {e}"), true),
                Ok(mut def) => {
                    n_formats += 1;
                    // Text logs print flight modes (`M`) by name ("ALT_HOLD"): kept as text.
                    for (k, l) in def.format.clone().bytes().enumerate() {
                        if l == b'M' {
                            def.kinds[k] = Kind::Text(MODE_TEXT);
                            if let Some(fi) = def.flat.iter_mut().find(|f| f.name == def.labels[k]) {
                                fi.ty = ScalarType::Char;
                            }
                        }
                    }
                    if let Some(&ti) = by_name.get(&def.name) {
                        if topics[ti].def.format != def.format || topics[ti].def.labels != def.labels {
                            c.skip(start, next, format!("FMT line {n_lines} skipped: {} redefined with another layout", def.name), true);
                        }
                        continue;
                    }
                    c.check_fields(&def.name, &def)?;
                    let selected = c.sel.wants_topic(&def.name);
                    let wanted: Vec<bool> = def
                        .labels
                        .iter()
                        .zip(&def.kinds)
                        .map(|(l, k)| selected && *k != Kind::Array16 && c.wants_field(&def.name, l))
                        .collect();
                    let builders = def.kinds.iter().map(|&k| Builder::new(k)).collect();
                    let role = match (def.name.as_str(), def.index("Name"), def.index("Value"), def.index("Message")) {
                        ("PARM", Some(i), Some(j), _) => Role::Param(i, j),
                        ("MSG", _, _, Some(i)) => Role::Message(i),
                        _ => Role::Plain,
                    };
                    let undatable_gps = if def.name.starts_with("GPS") && def.index("Week").is_none() && def.index("GWk").is_none() {
                        def.index("Status")
                    } else {
                        None
                    };
                    by_name.insert(def.name.clone(), topics.len());
                    topics.push(TextTopic { def, selected, wanted, builders, times: Vec::new(), count: 0, role, undatable_gps });
                }
            }
            continue;
        }
        if !seen_fmt {
            let b = line.trim_ascii();
            if !b.is_empty() {
                banner.push(b.to_string());
            }
            continue;
        }
        // A line of whitespace only: one empty field.
        if spans.len() == 1 && name.is_empty() {
            continue;
        }
        let ti = match last {
            Some(ti) if topics[ti].def.name == name => ti,
            _ => match by_name.get(name) {
                Some(&ti) => {
                    last = Some(ti);
                    ti
                }
                None => {
                    c.skip(start, next, format!("line {n_lines}: no FMT defines {:?}", name.chars().take(20).collect::<String>()), true);
                    continue;
                }
            },
        };
        let t = &topics[ti];
        let def = &t.def;
        let nf = def.kinds.len();
        let mut nv = spans.len() - 1;
        // A record with no fields prints as "NAME, " (one empty value).
        if nf == 0 && nv == 1 && spans[1].0 == spans[1].1 {
            nv = 0;
        }
        if nv != nf {
            c.skip(start, next, format!("malformed {name} record (line {n_lines}): {nv} values, its FMT has {nf}"), true);
            continue;
        }
        vals.clear();
        let mut bad = None;
        for (k, (&kd, &(a, b))) in def.kinds.iter().zip(&spans[1..]).enumerate() {
            match parse_value(kd, &line[a..b], a) {
                Ok(v) => vals.push(v),
                Err(e) => {
                    bad = Some(format!("malformed {name} record (line {n_lines}): {} {e}", def.labels[k]));
                    break;
                }
            }
        }
        if let Some(reason) = bad {
            c.skip(start, next, reason, true);
            continue;
        }
        let own = def.time.and_then(|tm| match vals[tm.field] {
            Parsed::Int(v) if v >= 0 => u64::try_from(v).ok().and_then(|x| x.checked_mul(tm.scale)),
            _ => None,
        });
        if let (false, Some(i)) = (gps_flagged, t.undatable_gps) {
            if let Parsed::Int(st) = vals[i] {
                if st >= 3 {
                    gps_flagged = true;
                    c.skip(
                        start,
                        next,
                        format!(
                            "{name} record (line {n_lines}) read and flagged: a 3D fix (Status {st}) without a GPS week field, so its GPS time of week cannot be dated"
                        ),
                        false,
                    );
                }
            }
        }
        if let Some(tm) = own {
            c.tick(tm);
        }
        let ts = own.unwrap_or(c.now());
        match t.role {
            Role::Param(i, j) => {
                if let (Parsed::Text(a, b), Parsed::Float(v)) = (vals[i], vals[j]) {
                    c.param(line[a..b].to_string(), v);
                }
            }
            Role::Message(i) => {
                if let Parsed::Text(a, b) = vals[i] {
                    c.message(if ts == NO_CLOCK { 0 } else { ts }, line[a..b].to_string());
                }
            }
            Role::Plain => {}
        }
        let t = &mut topics[ti];
        t.count += 1;
        if t.selected {
            t.times.push(ts);
            for (k, &v) in vals.iter().enumerate() {
                if t.wanted[k] {
                    push(&mut t.builders[k], v, line);
                }
            }
        }
    }
    // The banner: log number, firmware, free RAM, board.
    for (k, line) in banner.iter().enumerate() {
        if firmware(line).is_some() {
            c.banner(line);
            for rest in &banner[k + 1..] {
                if let Some(v) = rest.strip_prefix("Free RAM:") {
                    if let Ok(x) = v.trim().parse::<i64>() {
                        c.add_info("free_ram", Value::Int(x));
                    }
                } else if firmware(rest).is_none() && !c.info_idx.contains_key("hardware") {
                    c.add_info("hardware", Value::Str(rest.clone()));
                }
            }
        }
    }
    if !banner.is_empty() {
        c.add_info("banner", Value::Str(banner.join("\n")));
    }
    c.add_info("formats", Value::Int(n_formats as i64));
    c.add_info("lines", Value::Int(n_lines as i64));
    let mut out = Vec::new();
    for t in topics {
        if t.count == 0 {
            continue;
        }
        let mut columns = Vec::new();
        if t.selected {
            columns.push(("timestamp".to_string(), Column::U64(t.times)));
            for ((label, b), w) in t.def.labels.iter().zip(t.builders).zip(&t.wanted) {
                if !w {
                    continue;
                }
                let col = match b {
                    Builder::I8(v) => Column::I8(v),
                    Builder::U8(v) => Column::U8(v),
                    Builder::I16(v) => Column::I16(v),
                    Builder::U16(v) => Column::U16(v),
                    Builder::I32(v) => Column::I32(v),
                    Builder::U32(v) => Column::U32(v),
                    Builder::I64(v) => Column::I64(v),
                    Builder::U64(v) => Column::U64(v),
                    Builder::F64(v) => Column::F64(v),
                    Builder::Text(v) => {
                        c.log.text_columns.push(TextColumn { topic: t.def.name.clone(), instance: 0, field: label.clone(), values: v });
                        continue;
                    }
                };
                columns.push((label.clone(), col));
            }
        }
        // Text values are decoded as float64 whatever the binary width.
        let fields = t
            .def
            .flat
            .iter()
            .map(|f| {
                let ty = if matches!(f.ty, ScalarType::F32) { ScalarType::F64 } else { f.ty };
                FieldInfo { name: f.name.clone(), ty, offset: f.offset }
            })
            .collect();
        out.push(Topic { name: t.def.name.clone(), instance: 0, fields, columns, n_records: t.count, decoded: t.selected });
    }
    c.finish(out);
    Ok(c.log)
}

#[cfg(test)]
mod tests {
    use super::super::dataflash_writer::{DataFlashSpec, WData, WDfField, WDfMessage};
    use super::*;

    fn fld(name: &str, letter: u8, data: WData) -> WDfField {
        WDfField { name: name.into(), letter, data, unit: None, multiplier: None }
    }

    fn spec() -> DataFlashSpec {
        let n = 40;
        let t: Vec<u64> = (0..n).map(|i| 1_000_000 + 2500 * i as u64).collect();
        let mut s = DataFlashSpec { start_timestamp: 900_000, ..DataFlashSpec::default() };
        s.messages.push(WDfMessage {
            name: "RATE".into(),
            timestamps: t.clone(),
            fields: vec![
                fld("RDes", b'f', WData::Num(Column::F32((0..n).map(|i| i as f32 * 0.5).collect()))),
                fld("R", b'f', WData::Num(Column::F32((0..n).map(|i| i as f32 * 0.25).collect()))),
                fld("ROut", b'f', WData::Num(Column::F32((0..n).map(|i| -(i as f32) * 0.01).collect()))),
            ],
        });
        s.messages.push(WDfMessage {
            name: "ATT".into(),
            timestamps: t.iter().step_by(4).copied().collect(),
            fields: vec![
                fld("Roll", b'c', WData::Num(Column::F64((0..10).map(|i| i as f64 * 1.25 - 3.0).collect()))),
                fld("Lat", b'L', WData::Num(Column::F64((0..10).map(|i| 44.029_045_9 + i as f64 * 1e-7).collect()))),
                fld("Mode", b'M', WData::Num(Column::U8((0..10).collect()))),
                fld("Name", b'N', WData::Text((0..10).map(|i| format!("n{i}")).collect())),
                fld("Arr", b'a', WData::Num(Column::I16((0..320).map(|i| i as i16 - 100).collect()))),
                fld("H", b'g', WData::Num(Column::F64((0..10).map(|i| i as f64 * 0.5).collect()))),
            ],
        });
        s.parameters.push(("ATC_RAT_RLL_P".into(), 0.135));
        s.texts.push((1_010_000, "ArduCopter V4.5.7 (2a3dc4b7)".into()));
        s
    }

    #[test]
    fn written_log_reads_back_exactly() {
        let b = spec().to_bytes().unwrap();
        assert_eq!(crate::logs::detect(&b), Some(Format::DataFlashBinary));
        let log = read_binary(&b, &Selection::all()).unwrap();
        assert!(log.complete, "{:?}", log.skipped);
        let rate = log.topic("RATE", 0).unwrap();
        assert_eq!(rate.n_records, 40);
        assert_eq!(rate.column("R"), Some(&Column::F32((0..40).map(|i| i as f32 * 0.25).collect())));
        assert_eq!(rate.column("timestamp"), Some(&Column::U64((0..40).map(|i| 1_000_000 + 2500 * i).collect())));
        assert_eq!(rate.column("TimeUS"), rate.column("timestamp"));
        let att = log.topic("ATT", 0).unwrap();
        // Centidegrees: the stored integer round(x * 100), read back as integer / 100.
        let roll: Vec<f64> = (0..10).map(|i| (((i as f64 * 1.25 - 3.0) * 100.0).round()) / 100.0).collect();
        assert_eq!(att.column("Roll"), Some(&Column::F64(roll)));
        let lat: Vec<f64> = (0..10).map(|i| ((44.029_045_9 + i as f64 * 1e-7) * 1e7).round() / 1e7).collect();
        assert_eq!(att.column("Lat"), Some(&Column::F64(lat)));
        assert_eq!(att.column("Arr[3]"), Some(&Column::I16((0..10).map(|i| 32 * i + 3 - 100).collect())));
        assert_eq!(att.column("H"), Some(&Column::F32((0..10).map(|i| i as f32 * 0.5).collect())));
        let names = log.text_columns.iter().find(|c| c.topic == "ATT" && c.field == "Name").unwrap();
        assert_eq!(names.values[9], "n9");
        assert_eq!(log.parameters, vec![("ATC_RAT_RLL_P".to_string(), Value::Float(0.135f32 as f64))]);
        assert_eq!(log.messages[0].text, "ArduCopter V4.5.7 (2a3dc4b7)");
        assert_eq!(log.messages[0].timestamp, 1_010_000);
        let info: HashMap<_, _> = log.info.iter().cloned().collect();
        assert_eq!(info["firmware_version"], Value::Str("V4.5.7".into()));
        assert_eq!(info["firmware_hash"], Value::Str("2a3dc4b7".into()));
        assert_eq!(info["vehicle"], Value::Str("ArduCopter".into()));
        assert_eq!(log.start_timestamp, 900_000);
        assert_eq!(log.last_timestamp, 1_000_000 + 2500 * 39);
    }

    #[test]
    fn selection_decodes_only_what_is_named() {
        let b = spec().to_bytes().unwrap();
        let mut sel = Selection { topics: Some(vec!["ATT".into()]), ..Selection::default() };
        sel.fields.insert("ATT".into(), vec!["Roll".into(), "Name".into()]);
        let log = read_binary(&b, &sel).unwrap();
        let att = log.topic("ATT", 0).unwrap();
        assert_eq!(att.columns.iter().map(|c| c.0.as_str()).collect::<Vec<_>>(), ["timestamp", "Roll"]);
        assert_eq!(log.text_columns.len(), 1);
        let rate = log.topic("RATE", 0).unwrap();
        assert!(!rate.decoded && rate.columns.is_empty() && rate.n_records == 40);
        sel.fields.insert("ATT".into(), vec!["nope".into()]);
        assert!(matches!(read_binary(&b, &sel), Err(Error::InvalidParameter { .. })));
    }

    #[test]
    fn garbage_is_skipped_and_reported_and_a_cut_tail_keeps_the_prefix() {
        let b = spec().to_bytes().unwrap();
        let full = read_binary(&b, &Selection::all()).unwrap();
        let mut d = b.clone();
        let mid = d.len() * 2 / 3;
        // More than the longest record (100 bytes), so that a header is hit: DataFlash has no
        // checksum, damage inside one payload cannot be seen.
        for x in &mut d[mid..mid + 150] {
            *x = 0x55;
        }
        let log = read_binary(&d, &Selection::all()).unwrap();
        assert!(!log.complete);
        let s = &log.skipped[0];
        // The message holding `mid` is read as it is framed; the bytes after it are skipped.
        assert!(s.start as usize >= mid && s.start as usize <= mid + 150 && s.end as usize >= mid + 150, "{s:?}");
        assert!(s.reason.contains("unreadable"), "{s:?}");
        let (a, f) = (log.topic("RATE", 0).unwrap().n_records, full.topic("RATE", 0).unwrap().n_records);
        assert!(a < f && a + 10 >= f, "{a} of {f}");
        let cut = read_binary(&b[..b.len() - 5], &Selection::all()).unwrap();
        assert!(!cut.complete && cut.skipped.last().unwrap().reason.contains("cut"));
        assert_eq!(cut.topic("RATE", 0).unwrap().n_records + cut.topic("ATT", 0).map_or(0, |t| t.n_records), 49);
    }

    #[test]
    fn not_a_dataflash_log_names_what_was_found() {
        let e = read_binary(b"PK\x03\x04", &Selection::all()).unwrap_err().to_string();
        assert!(e.contains("a3 95 80") && e.contains("50 4b 03 04"), "{e}");
        assert!(read_text(b"hello\n", &Selection::all()).is_err());
    }

    #[test]
    fn text_log_records_and_malformed_lines() {
        let t = b"1\r\n\r\nArduCopter V3.0.1 (5c6503e2)\r\nFree RAM: 1331\r\nAPM 2\r\n\
FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format\r\n\
FMT, 129, 23, PARM, Nf, Name,Value\r\n\
FMT, 130, 35, GPS, BIBcLLeeEe, Status,Time,NSats,HDop,Lat,Lng,RelAlt,Alt,Spd,GCrs\r\n\
FMT, 1, 17, ATT, cccccCC, RollIn,Roll,PitchIn,Pitch,YawIn,Yaw,NavYaw\r\n\
PARM, RATE_RLL_P, 0.150000\r\n\
ATT, 0.00, -0.25, -11.33, -4.26, 0.00, 111.47, 110.71\r\n\
GPS, 3, 594438201, 6, 4.68, 44.0290459, -77.7367640, 3.13, 91.56, 0.00, 0.00\r\n\
ATT, 0.00, 0.19, -14.76\r\n\
ATT, 1.00, x, -14.76, -7.05, 0.00, 111.39, 110.71\r\n\
GPS, 3, 594438600, 6, 4.68, 44.0290437, -77.7367702, 3.06, 92.11, 0.75, 268.40\r\n\
ATT, 2.00, 0.15, -14.17, -8.98, 0.00, 111.40, 110.71\r\n";
        let log = read_text(t, &Selection::all()).unwrap();
        assert!(!log.complete);
        assert_eq!(log.skipped.len(), 3, "{:?}", log.skipped);
        assert!(log.skipped[0].reason.contains("flagged") && log.skipped[0].reason.contains("GPS"));
        assert!(log.skipped[1].reason.contains("3 values, its FMT has 7"));
        assert!(log.skipped[2].reason.contains("Roll"));
        let att = log.topic("ATT", 0).unwrap();
        assert_eq!(att.column("Roll"), Some(&Column::F64(vec![-0.25, 0.15])));
        // The first ATT precedes any clock: it takes the first clock value.
        assert_eq!(att.column("timestamp"), Some(&Column::U64(vec![594_438_201_000, 594_438_600_000])));
        let gps = log.topic("GPS", 0).unwrap();
        assert_eq!(gps.column("NSats"), Some(&Column::U8(vec![6, 6])));
        assert_eq!(gps.column("Time"), Some(&Column::U32(vec![594_438_201, 594_438_600])));
        assert_eq!(log.parameters, vec![("RATE_RLL_P".to_string(), Value::Float(0.15))]);
        let info: HashMap<_, _> = log.info.iter().cloned().collect();
        assert_eq!(info["firmware_version"], Value::Str("V3.0.1".into()));
        assert_eq!(info["free_ram"], Value::Int(1331));
        assert_eq!(info["hardware"], Value::Str("APM 2".into()));
        assert_eq!(info["formats"], Value::Int(4));
        // Cut inside the last line: that line is not read.
        let cut = read_text(&t[..t.len() - 10], &Selection::all()).unwrap();
        assert_eq!(cut.topic("ATT", 0).unwrap().n_records, 1);
        assert!(cut.skipped.last().unwrap().reason.contains("cut"));
    }

    #[test]
    fn text_numbers_parse_as_the_general_parser_does() {
        for s in ["0.00", "-0.00", ".5", "5.", "+2.25", "0.1", "359.08", "-39.4950310", "9007199254740993.0", "1e3", "inf", "-nan"] {
            let want: f64 = s.parse().unwrap();
            let Ok(Parsed::Float(v)) = parse_value(Kind::Plain(ScalarType::F32), s, 0) else { panic!("{s}") };
            assert_eq!(v.to_bits(), want.to_bits(), "{s}");
        }
        // 2^53 + 1 is not exact in f64: left to the general parser, which rounds it to even.
        assert_eq!(float_digits(b"9007199254740993"), None);
        assert_eq!(float_digits(b"9007199254740992"), Some(9_007_199_254_740_992.0));
        for s in ["", ".", "-", "1.2.3", "1,5", "0x10", "12345678901234567890"] {
            assert_eq!(float_digits(s.as_bytes()), None, "{s}");
        }
        assert!(parse_value(Kind::Plain(ScalarType::F64), "1.2.3", 0).is_err());
        for (s, v) in [("+7", 7i128), ("-128", -128), ("57.000000", 57), ("18446744073709551615", u64::MAX as i128)] {
            assert_eq!(parse_int(s), Some(v), "{s}");
        }
        assert_eq!(parse_int("99999999999999999999999"), Some(99_999_999_999_999_999_999_999));
        assert!(parse_value(Kind::Plain(ScalarType::U64), "18446744073709551616", 0).is_err());
        assert!(parse_value(Kind::Plain(ScalarType::I8), "-129", 0).is_err());
        assert_eq!(parse_value(Kind::Plain(ScalarType::I8), "-128", 0), Ok(Parsed::Int(-128)));
        assert_eq!(parse_value(Kind::Text(4), "AB", 7), Ok(Parsed::Text(7, 9)));
    }

    #[test]
    fn text_fields_are_trimmed_and_a_line_with_invalid_utf8_is_read_lossily() {
        let mut spans = Vec::new();
        split_fields(b" ATT ,\t1.5,, 2 ", &mut spans);
        assert_eq!(spans, vec![(1, 4), (7, 10), (11, 11), (13, 14)]);
        split_fields(b"", &mut spans);
        assert_eq!(spans, vec![(0, 0)]);
        let mut t = b"FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format\r\n\
FMT, 132, 67, MSG, Z, Message\r\n\
FMT, 1, 7, ATT, cc, Roll,Pitch\r\n"
            .to_vec();
        t.extend_from_slice(b"MSG, caf\xe9 ok\r\nATT,1.5,-2.25\r\n  \t\r\nATT, 2.00 ,\t3.00\r\n");
        let log = read_text(&t, &Selection::all()).unwrap();
        assert!(log.complete, "{:?}", log.skipped);
        assert_eq!(log.messages.len(), 1);
        assert_eq!(log.messages[0].text, "caf\u{fffd} ok");
        let att = log.topic("ATT", 0).unwrap();
        assert_eq!(att.column("Roll"), Some(&Column::F64(vec![1.5, 2.0])));
        assert_eq!(att.column("Pitch"), Some(&Column::F64(vec![-2.25, 3.0])));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
        #[test]
        fn random_bytes_never_panic_and_cuts_keep_the_prefix(tail in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..800), cut in 0usize..6000) {
            let b = spec().to_bytes().unwrap();
            let mut d = b[..b.len().min(700)].to_vec();
            d.extend_from_slice(&tail);
            let _ = read_binary(&d, &Selection::all());
            let mut raw = vec![0xA3, 0x95, 0x80];
            raw.extend_from_slice(&tail);
            let _ = read_binary(&raw, &Selection::all());
            let mut txt = b"FMT, 1, 17, ATT, cccccCC, RollIn,Roll,PitchIn,Pitch,YawIn,Yaw,NavYaw\n".to_vec();
            txt.extend_from_slice(&tail);
            let _ = read_text(&txt, &Selection::all());
            let c = cut.min(b.len());
            let r = read_binary(&b[..c], &Selection::all());
            if c >= 3 {
                let log = r.unwrap();
                // A cut between two messages cannot be told from a complete file (no end marker).
                proptest::prop_assert!(!log.complete || log.skipped.is_empty());
                proptest::prop_assert!(log.complete || log.skipped.last().unwrap().end == c as u64);
                let full = read_binary(&b, &Selection::all()).unwrap();
                for t in &log.topics {
                    let ft = full.topic(&t.name, t.instance).unwrap();
                    for (name, col) in &t.columns {
                        if t.name == "FMT" && name == "timestamp" {
                            // FMT records have no clock of their own: they take the first
                            // clock value of the file, which a cut before it does not hold.
                            continue;
                        }
                        let fc = ft.column(name).unwrap();
                        for i in 0..col.len() {
                            proptest::prop_assert_eq!(col.get_f64(i), fc.get_f64(i));
                        }
                    }
                }
            } else {
                proptest::prop_assert!(r.is_err());
            }
        }

        #[test]
        fn short_decimals_parse_to_the_same_f64_as_the_general_parser(m in 0u64..10_000_000_000_000_000_000, point in 0usize..21, neg in proptest::prelude::any::<bool>()) {
            let digits = m.to_string();
            let s = if point == 0 {
                digits
            } else {
                let p = digits.len().saturating_sub(point.min(digits.len()));
                format!("{}.{}", &digits[..p], &digits[p..])
            };
            let s = if neg { format!("-{s}") } else { s };
            let want: f64 = s.parse().unwrap();
            if let Some(v) = float_digits(s.as_bytes()) {
                proptest::prop_assert_eq!(v.to_bits(), want.to_bits(), "{}", s);
            }
            match parse_value(Kind::Plain(ScalarType::F64), &s, 0).unwrap() {
                Parsed::Float(v) => proptest::prop_assert_eq!(v.to_bits(), want.to_bits(), "{}", s),
                other => proptest::prop_assert!(false, "{:?}", other),
            }
        }

        #[test]
        fn byte_search_finds_the_first_occurrence(h in proptest::collection::vec(0u8..4, 0..70), x in 0u8..5) {
            proptest::prop_assert_eq!(find_byte(&h, x), h.iter().position(|&c| c == x));
        }

        #[test]
        fn flipped_bytes_never_panic(idx in proptest::collection::vec(0usize..100_000, 1..8), val in proptest::prelude::any::<u8>()) {
            let mut b = spec().to_bytes().unwrap();
            let n = b.len();
            for i in idx {
                b[3 + i % (n - 3)] ^= val | 1;
            }
            let _ = read_binary(&b, &Selection::all());
        }
    }
}
