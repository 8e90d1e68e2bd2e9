//! Betaflight / INAV / Cleanflight blackbox reader (`.bbl`, `.bfl`, `.txt`).
//!
//! A blackbox file holds one or more logs (one per arming), each starting with the line
//! `H Product:Blackbox flight data recorder by Nicholas Sherlock`. A log is a block of header
//! lines `H name:value` followed by binary frames, each a marker byte and its fields:
//! `I` (intra: a main frame coded against nothing or fixed references), `P` (inter: a main
//! frame coded against the previous one or two main frames), `S` (slow: flight modes, state),
//! `G` (GNSS), `H` (GNSS home) and `E` (events: sync beep, logging resume, in-flight
//! adjustment, flight-mode change, disarm, log end). The header lines `Field X name|signed|
//! predictor|encoding` define every field of frame kind X: how its bits are read (encoding) and
//! what the read value is added to (predictor).
//!
//! The decoder follows the reference decoder of the format (Betaflight's blackbox-tools) in its
//! damage handling, so that frame counts agree with it:
//! - a frame is accepted only when it is at most [`MAX_FRAME_LEN`] bytes long and is followed by
//!   a frame marker or by the clean end of the log; otherwise it is corrupt: the bytes from its
//!   marker on are searched again for the next marker, one byte on, and the main stream loses
//!   synchronisation;
//! - while the main stream is not synchronised, P frames (deltas against a history that may be
//!   wrong) are decoded to find their end but not delivered; the next I frame resynchronises;
//! - a main frame whose loop iteration or time goes backwards, or jumps forward by
//!   [`MAX_ITERATION_JUMP`] iterations or [`MAX_TIME_JUMP_US`] µs or more, desynchronises the
//!   stream (a logging-resume event moves the reference point so that a planned jump passes);
//! - the 32-bit microsecond time is unwrapped to 64 bits.
//!
//! Everything skipped is reported in [`Log::skipped`]; a log that has skipped bytes, is cut
//! inside a frame or has no end-of-log event is not complete.
//!
//! Topics of one log: `main` (I and P frames in file order, which is time order; the columns are
//! the header's field names, `timestamp` is the unwrapped `time` in µs), `slow`, `gnss`,
//! `gnss_home` (each frame stamped with the time of the newest main frame before it; `gnss` keeps
//! its own `time` field), and `events` (`event` code, `arg0`, `arg1`, stamped like slow frames;
//! the sync-beep and logging-resume events carry their own time). Headers go into
//! [`Log::info`] (product, data version, firmware, board, craft, frame intervals, log index and
//! count, field definitions) and [`Log::parameters`] (everything else, e.g. PIDs and filters).
//!
//! Several logs in one file: [`read`] decodes log 0; [`read_index`] log `k`; [`count_logs`]
//! counts them. Each log is decoded from its own byte range (start marker to the next start
//! marker or the end of the file) and reports absolute file offsets.

use super::{describe_bytes, Column, FieldInfo, Format, Log, LogReader, LoggedMessage, ScalarType, Selection, Skipped, Topic, Value};
use crate::error::{Error, Result};

/// The line every log of a file starts with.
pub const LOG_START: &[u8] = b"H Product:Blackbox flight data recorder by Nicholas Sherlock\n";
/// Most fields a frame kind may define (the reference decoder's limit).
pub const MAX_FIELDS: usize = 128;
/// Longest frame accepted, in bytes after the marker (the reference decoder's limit).
pub const MAX_FRAME_LEN: usize = 256;
/// Longest header line read, in bytes.
pub const MAX_HEADER_LINE: usize = 1024;
/// Most logs counted in one file.
pub const MAX_LOGS: usize = 10_000;
/// A main frame may advance the time by less than this (10 s) and stay synchronised.
pub const MAX_TIME_JUMP_US: i64 = 10_000_000;
/// A main frame may advance the loop iteration by less than this and stay synchronised.
pub const MAX_ITERATION_JUMP: i64 = 5_000;

/// Field encodings (`Field X encoding`).
mod enc {
    pub const SIGNED_VB: i64 = 0;
    pub const UNSIGNED_VB: i64 = 1;
    pub const NEG_14BIT: i64 = 3;
    pub const TAG8_8SVB: i64 = 6;
    pub const TAG2_3S32: i64 = 7;
    pub const TAG8_4S16: i64 = 8;
    #[allow(dead_code)]
    pub const NULL: i64 = 9;
    pub const TAG2_3SVARIABLE: i64 = 10;
}

/// Field predictors (`Field X predictor`).
mod pred {
    pub const ZERO: i64 = 0;
    pub const PREVIOUS: i64 = 1;
    pub const STRAIGHT_LINE: i64 = 2;
    pub const AVERAGE_2: i64 = 3;
    pub const MINTHROTTLE: i64 = 4;
    pub const MOTOR_0: i64 = 5;
    pub const INCREMENT: i64 = 6;
    pub const HOME_COORD: i64 = 7;
    pub const P1500: i64 = 8;
    pub const VBATREF: i64 = 9;
    pub const LAST_MAIN_FRAME_TIME: i64 = 10;
    pub const MINMOTOR: i64 = 11;
    /// Internal: the second of a pair of home-coordinate fields (longitude).
    pub const HOME_COORD_1: i64 = 256;
}

/// Event codes of `E` frames.
pub mod event {
    pub const SYNC_BEEP: u8 = 0;
    pub const INFLIGHT_ADJUSTMENT: u8 = 13;
    pub const LOGGING_RESUME: u8 = 14;
    pub const DISARM: u8 = 15;
    pub const FLIGHT_MODE: u8 = 30;
    pub const IMU_FAILURE: u8 = 40;
    pub const LOG_END: u8 = 255;
}

/// Reader of blackbox files.
pub struct BlackboxReader;

impl LogReader for BlackboxReader {
    fn format(&self) -> Format {
        Format::Blackbox
    }

    fn read(&self, bytes: &[u8], selection: &Selection) -> Result<Log> {
        read(bytes, selection)
    }
}

/// Byte offsets where the logs of a file start (at most [`MAX_LOGS`]).
pub fn log_starts(bytes: &[u8]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut from = 0usize;
    while from + LOG_START.len() <= bytes.len() && out.len() < MAX_LOGS {
        match memchr_find(&bytes[from..], LOG_START) {
            Some(i) => {
                out.push(from + i);
                from += i + LOG_START.len();
            }
            None => break,
        }
    }
    out
}

/// Number of logs in the file.
pub fn count_logs(bytes: &[u8]) -> usize {
    log_starts(bytes).len()
}

fn memchr_find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    let first = needle[0];
    let mut i = 0usize;
    while i + needle.len() <= hay.len() {
        match hay[i..hay.len() - needle.len() + 1].iter().position(|&b| b == first) {
            Some(k) => {
                let j = i + k;
                if &hay[j..j + needle.len()] == needle {
                    return Some(j);
                }
                i = j + 1;
            }
            None => return None,
        }
    }
    None
}

/// Decodes the first log of the file.
pub fn read(bytes: &[u8], selection: &Selection) -> Result<Log> {
    read_index(bytes, selection, 0)
}

/// Decodes log `index` (0-based) of the file.
pub fn read_index(bytes: &[u8], selection: &Selection, index: usize) -> Result<Log> {
    let starts = log_starts(bytes);
    if starts.is_empty() {
        return Err(Error::LogFormat {
            reason: format!(
                "not a Betaflight blackbox log: expected the line \"H Product:Blackbox flight data recorder by Nicholas Sherlock\", found {}",
                describe_bytes(bytes)
            ),
            offset: 0,
        });
    }
    if index >= starts.len() {
        return Err(Error::invalid("index", index, &format!("a log index in 0..{} (the file holds {} logs)", starts.len(), starts.len())));
    }
    let end = if index + 1 < starts.len() { starts[index + 1] } else { bytes.len() };
    let mut log = decode_log(bytes, starts[index], end, selection)?;
    log.info.push(("log_index".into(), Value::UInt(index as u64)));
    log.info.push(("log_count".into(), Value::UInt(starts.len() as u64)));
    log.info.push(("log_offset".into(), Value::UInt(starts[index] as u64)));
    Ok(log)
}

/// One field of a frame kind.
#[derive(Debug, Clone)]
struct Def {
    name: String,
    signed: bool,
    predictor: i64,
    encoding: i64,
}

/// The definition of one frame kind, as far as the headers give it.
#[derive(Debug, Clone, Default)]
struct KindDef {
    names: Vec<String>,
    signed: Vec<i64>,
    predictor: Vec<i64>,
    encoding: Vec<i64>,
}

/// Settings from the headers that the predictors and the frame schedule use.
#[derive(Debug, Clone)]
struct Config {
    data_version: i64,
    i_interval: i64,
    p_num: i64,
    p_denom: i64,
    minthrottle: i64,
    motor_low: i64,
    vbatref: i64,
}

impl Default for Config {
    // The reference decoder's defaults for headers a log omits.
    fn default() -> Self {
        Config { data_version: 1, i_interval: 32, p_num: 1, p_denom: 1, minthrottle: 1150, motor_low: 1150, vbatref: 4095 }
    }
}

fn parse_int(s: &str) -> Option<i64> {
    let s = s.trim();
    // atoi semantics: leading sign and digits, the rest ignored.
    let b = s.as_bytes();
    let mut i = 0;
    let neg = if !b.is_empty() && (b[0] == b'-' || b[0] == b'+') {
        i = 1;
        b[0] == b'-'
    } else {
        false
    };
    let start = i;
    let mut v: i64 = 0;
    while i < b.len() && b[i].is_ascii_digit() && i - start < 18 {
        v = v * 10 + (b[i] - b'0') as i64;
        i += 1;
    }
    if i == start {
        return None;
    }
    Some(if neg { -v } else { v })
}

fn int_list(s: &str) -> Vec<i64> {
    s.split(',').take(MAX_FIELDS + 1).map(|x| parse_int(x).unwrap_or(0)).collect()
}

fn header_value(v: &str) -> Value {
    let t = v.trim();
    if !t.contains(',') {
        if let Ok(i) = t.parse::<i64>() {
            return Value::Int(i);
        }
        if let Ok(f) = t.parse::<f64>() {
            if f.is_finite() && t.chars().any(|c| c == '.') {
                return Value::Float(f);
            }
        }
    }
    Value::Str(t.to_string())
}

/// Header names that describe the log rather than tune the craft.
const INFO_KEYS: &[&str] = &[
    "Product",
    "Data version",
    "I interval",
    "P interval",
    "P ratio",
    "Firmware type",
    "Firmware revision",
    "Firmware date",
    "Board information",
    "Log start datetime",
    "Craft name",
];

/// A byte cursor over one log's range. Reading past the end yields zeros and sets `eof`, as
/// a truncated frame must still be "decoded" to find out that it is truncated.
struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
    end: usize,
    eof: bool,
}

impl<'a> Cursor<'a> {
    #[inline]
    fn byte(&mut self) -> u8 {
        if self.pos < self.end {
            let v = self.b[self.pos];
            self.pos += 1;
            v
        } else {
            self.eof = true;
            0
        }
    }

    /// Unsigned variable-byte: 7 bits per byte, low group first, at most 5 bytes (a longer
    /// run is invalid and reads as 0, as the reference decoder does).
    #[inline]
    fn uvb(&mut self) -> u32 {
        let mut result: u64 = 0;
        for k in 0..5 {
            let c = self.byte();
            result |= ((c & 0x7f) as u64) << (7 * k);
            if c < 0x80 {
                return result as u32;
            }
            if self.eof {
                return 0;
            }
        }
        0
    }

    /// Signed variable-byte: zig-zag coded unsigned VB.
    #[inline]
    fn svb(&mut self) -> i32 {
        let u = self.uvb();
        ((u >> 1) as i32) ^ (-((u & 1) as i32))
    }
}

#[inline]
fn sext(v: u32, bits: u32) -> i32 {
    let s = 32 - bits;
    ((v << s) as i32) >> s
}

fn neg_14bit(u: u32) -> i32 {
    // Reference: sign-extend from 14 bits through int16, then negate.
    let e = if u & 0x2000 != 0 { ((u | 0xC000) as u16 as i16) as i32 } else { u as i32 };
    e.wrapping_neg()
}

fn tag2_3s32(c: &mut Cursor, out: &mut [i64; 8]) {
    let lead = c.byte() as u32;
    match lead >> 6 {
        0 => {
            out[0] = sext((lead >> 4) & 3, 2) as i64;
            out[1] = sext((lead >> 2) & 3, 2) as i64;
            out[2] = sext(lead & 3, 2) as i64;
        }
        1 => {
            out[0] = sext(lead & 0x0f, 4) as i64;
            let b = c.byte() as u32;
            out[1] = sext(b >> 4, 4) as i64;
            out[2] = sext(b & 0x0f, 4) as i64;
        }
        2 => {
            out[0] = sext(lead & 0x3f, 6) as i64;
            out[1] = sext(c.byte() as u32 & 0x3f, 6) as i64;
            out[2] = sext(c.byte() as u32 & 0x3f, 6) as i64;
        }
        _ => {
            let mut sel = lead;
            for o in out.iter_mut().take(3) {
                *o = match sel & 3 {
                    0 => sext(c.byte() as u32, 8) as i64,
                    1 => {
                        let a = c.byte() as u32;
                        sext(a | (c.byte() as u32) << 8, 16) as i64
                    }
                    2 => {
                        let a = c.byte() as u32;
                        let b = c.byte() as u32;
                        sext(a | b << 8 | (c.byte() as u32) << 16, 24) as i64
                    }
                    _ => {
                        let a = c.byte() as u32;
                        let b = c.byte() as u32;
                        let d = c.byte() as u32;
                        (a | b << 8 | d << 16 | (c.byte() as u32) << 24) as i32 as i64
                    }
                };
                sel >>= 2;
            }
        }
    }
}

fn tag2_3svariable(c: &mut Cursor, out: &mut [i64; 8]) {
    let lead = c.byte() as u32;
    match lead >> 6 {
        1 => {
            // 5, 5 and 4 bits.
            let b1 = c.byte() as u32;
            out[0] = sext((lead & 0x3e) >> 1, 5) as i64;
            out[1] = sext(((lead & 0x01) << 4) | (b1 >> 4), 5) as i64;
            out[2] = sext(b1 & 0x0f, 4) as i64;
        }
        2 => {
            // 8, 7 and 7 bits.
            let b1 = c.byte() as u32;
            let b2 = c.byte() as u32;
            out[0] = sext(((lead & 0x3f) << 2) | (b1 >> 6), 8) as i64;
            out[1] = sext(((b1 & 0x3f) << 1) | (b2 >> 7), 7) as i64;
            out[2] = sext(b2 & 0x7f, 7) as i64;
        }
        _ => {
            // 2-bit fields and 8/16/24/32-bit fields are laid out as in tag2_3s32.
            c.pos -= 1;
            tag2_3s32(c, out);
        }
    }
}

fn tag8_4s16(c: &mut Cursor, out: &mut [i64; 8], version: i64) {
    let mut sel = c.byte() as u32;
    if version < 2 {
        // Version 1: 4-bit fields come in pairs sharing a byte (low nibble first), 16-bit
        // fields little-endian.
        let mut i = 0usize;
        while i < 4 {
            match sel & 3 {
                0 => out[i] = 0,
                1 => {
                    let b = c.byte() as u32;
                    out[i] = sext(b & 0x0f, 4) as i64;
                    if i + 1 < 4 {
                        i += 1;
                        sel >>= 2;
                        out[i] = sext(b >> 4, 4) as i64;
                    }
                }
                2 => out[i] = sext(c.byte() as u32, 8) as i64,
                _ => {
                    let a = c.byte() as u32;
                    out[i] = sext(a | (c.byte() as u32) << 8, 16) as i64;
                }
            }
            sel >>= 2;
            i += 1;
        }
        return;
    }
    // Version 2: fields packed on nibble boundaries, high nibble first, 16-bit big-endian.
    let mut half = false;
    let mut buf: u32 = 0;
    for o in out.iter_mut().take(4) {
        *o = match sel & 3 {
            0 => 0,
            1 => {
                if !half {
                    buf = c.byte() as u32;
                    half = true;
                    sext(buf >> 4, 4) as i64
                } else {
                    half = false;
                    sext(buf & 0x0f, 4) as i64
                }
            }
            2 => {
                if !half {
                    sext(c.byte() as u32, 8) as i64
                } else {
                    let hi = (buf & 0x0f) << 4;
                    buf = c.byte() as u32;
                    sext(hi | buf >> 4, 8) as i64
                }
            }
            _ => {
                if !half {
                    let a = c.byte() as u32;
                    sext(a << 8 | c.byte() as u32, 16) as i64
                } else {
                    let a = c.byte() as u32;
                    let b = c.byte() as u32;
                    let v = ((buf & 0x0f) << 12) | (a << 4) | (b >> 4);
                    buf = b;
                    sext(v, 16) as i64
                }
            }
        };
        sel >>= 2;
    }
}

fn tag8_8svb(c: &mut Cursor, out: &mut [i64; 8], count: usize) {
    if count == 1 {
        out[0] = c.svb() as i64;
        return;
    }
    let mut head = c.byte();
    for o in out.iter_mut().take(count) {
        *o = if head & 1 != 0 { c.svb() as i64 } else { 0 };
        head >>= 1;
    }
}

/// Frame kinds with field definitions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    I,
    P,
    G,
    H,
    S,
}

fn is_marker(b: u8) -> bool {
    matches!(b, b'I' | b'P' | b'G' | b'H' | b'S' | b'E')
}

/// The context the predictors read.
struct Refs<'h> {
    cfg: &'h Config,
    prev: Option<&'h [i64]>,
    prev2: Option<&'h [i64]>,
    motor0: Option<usize>,
    home: [i64; 2],
    last_main_time: Option<i64>,
    skipped: i64,
}

/// Decodes the fields of one frame into `frame` (one value per field, predictors applied,
/// each value wrapped to 32 bits as the field's signedness says).
fn parse_frame(c: &mut Cursor, defs: &[Def], frame: &mut [i64], r: &Refs) {
    let n = defs.len();
    let mut vals = [0i64; 8];
    let mut i = 0usize;
    while i < n {
        let d = &defs[i];
        if d.predictor == pred::INCREMENT {
            frame[i] = wrap(d, r.skipped + 1 + r.prev.map_or(0, |p| p[i]));
            i += 1;
            continue;
        }
        let group = match d.encoding {
            enc::TAG8_4S16 => {
                tag8_4s16(c, &mut vals, r.cfg.data_version);
                4
            }
            enc::TAG2_3S32 => {
                tag2_3s32(c, &mut vals);
                3
            }
            enc::TAG2_3SVARIABLE => {
                tag2_3svariable(c, &mut vals);
                3
            }
            enc::TAG8_8SVB => {
                let mut j = i + 1;
                while j < i + 8 && j < n && defs[j].encoding == enc::TAG8_8SVB {
                    j += 1;
                }
                tag8_8svb(c, &mut vals, j - i);
                j - i
            }
            enc::SIGNED_VB => {
                vals[0] = c.svb() as i64;
                1
            }
            enc::UNSIGNED_VB => {
                vals[0] = c.uvb() as i64;
                1
            }
            enc::NEG_14BIT => {
                vals[0] = neg_14bit(c.uvb()) as i64;
                1
            }
            _ => {
                // NULL: nothing stored.
                vals[0] = 0;
                1
            }
        };
        // A group never runs past the last field (the definitions were checked for that).
        for (k, &raw) in vals.iter().enumerate().take(group.min(n - i)) {
            let f = i + k;
            let v = predict(&defs[f], f, raw, frame, r);
            frame[f] = wrap(&defs[f], v);
        }
        i += group;
    }
}

#[inline]
fn wrap(d: &Def, v: i64) -> i64 {
    if d.signed {
        v as i32 as i64
    } else {
        v as u32 as i64
    }
}

#[inline]
fn predict(d: &Def, i: usize, v: i64, frame: &[i64], r: &Refs) -> i64 {
    match d.predictor {
        pred::ZERO => v,
        pred::PREVIOUS => v.wrapping_add(r.prev.map_or(0, |p| p[i])),
        pred::STRAIGHT_LINE => match (r.prev, r.prev2) {
            (Some(p), Some(q)) => v.wrapping_add(2i64.wrapping_mul(p[i]).wrapping_sub(q[i])),
            _ => v,
        },
        pred::AVERAGE_2 => match (r.prev, r.prev2) {
            // Integer mean, truncated towards zero (C division).
            (Some(p), Some(q)) => v.wrapping_add(p[i].wrapping_add(q[i]) / 2),
            _ => v,
        },
        pred::MINTHROTTLE => v.wrapping_add(r.cfg.minthrottle),
        pred::MOTOR_0 => v.wrapping_add(r.motor0.map_or(0, |m| frame[m])),
        pred::HOME_COORD => v.wrapping_add(r.home[0]),
        pred::HOME_COORD_1 => v.wrapping_add(r.home[1]),
        pred::P1500 => v.wrapping_add(1500),
        pred::VBATREF => v.wrapping_add(r.cfg.vbatref),
        pred::LAST_MAIN_FRAME_TIME => v.wrapping_add(r.last_main_time.unwrap_or(0)),
        pred::MINMOTOR => v.wrapping_add(r.cfg.motor_low),
        _ => v,
    }
}

/// Builds the field list of a frame kind, or says why it cannot be decoded.
fn build_defs(kind: Kind, k: &KindDef, names_from: Option<&KindDef>) -> std::result::Result<Vec<Def>, String> {
    let (names, signed) = match names_from {
        Some(i) => (&i.names, &i.signed),
        None => (&k.names, &k.signed),
    };
    if names.is_empty() {
        return Err(format!("no field names for {kind:?} frames"));
    }
    if names.len() > MAX_FIELDS {
        return Err(format!("{kind:?} frames define {} fields, more than the {MAX_FIELDS} accepted", names.len()));
    }
    let mut out = Vec::with_capacity(names.len());
    for (i, n) in names.iter().enumerate() {
        let e = k.encoding.get(i).copied().unwrap_or(0);
        let mut p = k.predictor.get(i).copied().unwrap_or(0);
        if !matches!(e, 0 | 1 | 3 | 6 | 7 | 8 | 9 | 10) {
            return Err(format!("field {n} of {kind:?} frames has encoding {e}, which quadid does not know"));
        }
        if !(0..=11).contains(&p) {
            return Err(format!("field {n} of {kind:?} frames has predictor {p}, which quadid does not know"));
        }
        // Home-coordinate predictors come in (latitude, longitude) pairs with one id.
        if kind == Kind::G && p == pred::HOME_COORD && i > 0 && out.last().is_some_and(|d: &Def| d.predictor == pred::HOME_COORD) {
            p = pred::HOME_COORD_1;
        }
        out.push(Def { name: n.clone(), signed: signed.get(i).copied().unwrap_or(0) != 0, predictor: p, encoding: e });
    }
    // A group encoding must have all its members.
    let mut i = 0;
    while i < out.len() {
        let g = match out[i].encoding {
            enc::TAG8_4S16 => 4,
            enc::TAG2_3S32 | enc::TAG2_3SVARIABLE => 3,
            _ => 1,
        };
        if i + g > out.len() {
            return Err(format!("field {} of {kind:?} frames starts a group of {g} fields past the last field", out[i].name));
        }
        i += g;
    }
    Ok(out)
}

/// Column storage of one decoded topic.
struct Store {
    name: &'static str,
    fields: Vec<(String, bool)>,
    /// Which field indexes are kept (selection), in order.
    keep: Vec<usize>,
    cols: Vec<Vec<i64>>,
    ts: Vec<u64>,
    decoded: bool,
    n: usize,
}

impl Store {
    fn new(name: &'static str, defs: &[(String, bool)], sel: &Selection) -> Store {
        let decoded = sel.wants_topic(name);
        let keep: Vec<usize> = if !decoded {
            Vec::new()
        } else {
            match sel.fields.get(name) {
                Some(want) => (0..defs.len()).filter(|&i| want.iter().any(|w| *w == defs[i].0)).collect(),
                None => (0..defs.len()).collect(),
            }
        };
        Store { name, fields: defs.to_vec(), cols: vec![Vec::new(); keep.len()], keep, ts: Vec::new(), decoded, n: 0 }
    }

    #[inline]
    fn push(&mut self, ts: u64, vals: &[i64]) {
        self.n += 1;
        if !self.decoded {
            return;
        }
        self.ts.push(ts);
        for (c, &k) in self.cols.iter_mut().zip(&self.keep) {
            c.push(vals[k]);
        }
    }

    fn into_topic(self) -> Topic {
        let ty = |s: bool| if s { ScalarType::I32 } else { ScalarType::U32 };
        let mut fields = vec![FieldInfo { name: "timestamp".into(), ty: ScalarType::U64, offset: 0 }];
        for (i, (n, s)) in self.fields.iter().enumerate() {
            fields.push(FieldInfo { name: n.clone(), ty: ty(*s), offset: i + 1 });
        }
        let mut columns = Vec::new();
        if self.decoded {
            columns.push(("timestamp".to_string(), Column::U64(self.ts)));
            for (c, &k) in self.cols.into_iter().zip(&self.keep) {
                let (n, s) = &self.fields[k];
                let col = if *s {
                    Column::I32(c.into_iter().map(|v| v as i32).collect())
                } else {
                    Column::U32(c.into_iter().map(|v| v as u32).collect())
                };
                columns.push((n.clone(), col));
            }
        }
        Topic { name: self.name.to_string(), instance: 0, fields, columns, n_records: self.n, decoded: self.decoded }
    }
}

/// Appends a skipped range, merging it with the previous one when they touch.
fn skip(log: &mut Log, start: usize, end: usize, reason: &str) {
    if let Some(last) = log.skipped.last_mut() {
        if last.end == start as u64 && last.reason.starts_with(reason) {
            last.end = end as u64;
            return;
        }
    }
    log.skipped.push(Skipped { start: start as u64, end: end as u64, reason: reason.to_string() });
}

fn event_name(code: u8) -> &'static str {
    match code {
        event::SYNC_BEEP => "sync beep",
        event::INFLIGHT_ADJUSTMENT => "in-flight adjustment",
        event::LOGGING_RESUME => "logging resume",
        event::DISARM => "disarm",
        event::FLIGHT_MODE => "flight mode",
        event::IMU_FAILURE => "IMU failure",
        event::LOG_END => "log end",
        _ => "unknown",
    }
}

/// Decodes the log in `bytes[start..end]`.
fn decode_log(bytes: &[u8], start: usize, end: usize, sel: &Selection) -> Result<Log> {
    let mut log = Log { format: Some(Format::Blackbox), complete: true, n_bytes: bytes.len() as u64, ..Log::default() };
    let mut cfg = Config::default();
    let mut kinds: [KindDef; 5] = Default::default();
    let kind_index = |c: u8| match c {
        b'I' => Some(0),
        b'P' => Some(1),
        b'G' => Some(2),
        b'H' => Some(3),
        b'S' => Some(4),
        _ => None,
    };
    let mut field_lines: Vec<(String, Value)> = Vec::new();
    // -- headers: lines `H name:value` until the first frame marker.
    let mut pos = start;
    let mut p_interval_seen = false;
    while pos < end {
        let c = bytes[pos];
        if c == b'H' && pos + 1 < end && bytes[pos + 1] == b' ' {
            let body = pos + 2;
            let lim = end.min(body + MAX_HEADER_LINE);
            let nl = bytes[body..lim].iter().position(|&b| b == b'\n' || b == 0);
            let Some(k) = nl else {
                // Cut or overlong line: the reference skips what it read.
                skip(&mut log, pos, lim, "header line without an end");
                pos = lim;
                continue;
            };
            let line_end = body + k;
            if bytes[line_end] == 0 {
                skip(&mut log, pos, line_end + 1, "header line with a NUL byte");
                pos = line_end + 1;
                continue;
            }
            let line = String::from_utf8_lossy(&bytes[body..line_end]).into_owned();
            pos = line_end + 1;
            let Some((name, value)) = line.split_once(':') else { continue };
            if let Some(rest) = name.strip_prefix("Field ") {
                let mut it = rest.splitn(2, ' ');
                let kc = it.next().and_then(|s| s.bytes().next());
                let prop = it.next().unwrap_or("");
                if let Some(ki) = kc.and_then(kind_index) {
                    let kd = &mut kinds[ki];
                    match prop {
                        "name" => kd.names = value.split(',').take(MAX_FIELDS + 1).map(|s| s.to_string()).collect(),
                        "signed" => kd.signed = int_list(value),
                        "predictor" => kd.predictor = int_list(value),
                        "encoding" => kd.encoding = int_list(value),
                        _ => {}
                    }
                }
                field_lines.push((name.to_string(), Value::Str(value.to_string())));
                continue;
            }
            match name {
                "I interval" => cfg.i_interval = parse_int(value).unwrap_or(32).max(1),
                "P interval" => {
                    p_interval_seen = true;
                    // `num/denom` (Cleanflight, Betaflight 3) or `denom` (Betaflight 4: one frame
                    // every `denom` iterations).
                    if let Some((a, b)) = value.split_once('/') {
                        cfg.p_num = parse_int(a).unwrap_or(1);
                        cfg.p_denom = parse_int(b).unwrap_or(1);
                    } else {
                        cfg.p_num = 1;
                        cfg.p_denom = parse_int(value).unwrap_or(1);
                    }
                }
                "Data version" => cfg.data_version = parse_int(value).unwrap_or(1),
                "minthrottle" => {
                    cfg.minthrottle = parse_int(value).unwrap_or(1150);
                    cfg.motor_low = cfg.minthrottle;
                }
                "motorOutput" => cfg.motor_low = parse_int(value.split(',').next().unwrap_or("")).unwrap_or(cfg.motor_low),
                "vbatref" => cfg.vbatref = parse_int(value).unwrap_or(4095),
                _ => {}
            }
            let v = header_value(value);
            if INFO_KEYS.contains(&name) {
                log.info.push((name.to_string(), v));
            } else {
                log.parameters.push((name.to_string(), v));
            }
            continue;
        }
        if is_marker(c) {
            break;
        }
        // Garbage before the first frame: skipped silently by the reference; reported here.
        skip(&mut log, pos, pos + 1, "bytes between the headers and the first frame");
        pos += 1;
    }
    // Keep the schedule sane: 1 <= num <= denom, both bounded.
    cfg.p_denom = cfg.p_denom.clamp(1, 1 << 20);
    cfg.p_num = cfg.p_num.clamp(1, cfg.p_denom);
    cfg.i_interval = cfg.i_interval.clamp(1, 1 << 20);
    let _ = p_interval_seen;
    log.version = cfg.data_version.clamp(0, u32::MAX as i64) as u32;
    log.info.extend(field_lines);

    let i_defs = build_defs(Kind::I, &kinds[0], None);
    let p_defs = build_defs(Kind::P, &kinds[1], Some(&kinds[0]));
    let (i_defs, p_defs) = match (i_defs, p_defs) {
        (Ok(a), Ok(b)) if a.len() == b.len() => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            log.complete = false;
            skip(&mut log, pos, end, &format!("main frames cannot be decoded: {e}"));
            return Ok(log);
        }
        _ => {
            log.complete = false;
            skip(&mut log, pos, end, "main frames cannot be decoded: I and P frames define different field counts");
            return Ok(log);
        }
    };
    let opt = |k: Kind, d: &KindDef| if d.names.is_empty() { None } else { Some(build_defs(k, d, None)) };
    let g_defs = opt(Kind::G, &kinds[2]);
    let h_defs = opt(Kind::H, &kinds[3]);
    let s_defs = opt(Kind::S, &kinds[4]);

    let nf = i_defs.len();
    let idx = |n: &str| i_defs.iter().position(|d| d.name == n);
    let it_idx = idx("loopIteration").unwrap_or(0);
    let time_idx = idx("time").unwrap_or(1.min(nf - 1));
    let motor0 = idx("motor[0]");
    let home_idx = h_defs.as_ref().and_then(|h| h.as_ref().ok()).map(|h| {
        [h.iter().position(|d| d.name == "GPS_home[0]").unwrap_or(0), h.iter().position(|d| d.name == "GPS_home[1]").unwrap_or(1)]
    });
    let g_time = g_defs.as_ref().and_then(|g| g.as_ref().ok()).and_then(|g| g.iter().position(|d| d.name == "time"));

    let names = |d: &[Def]| d.iter().map(|x| (x.name.clone(), x.signed)).collect::<Vec<_>>();
    let mut main = Store::new("main", &names(&i_defs), sel);
    let mut slow = s_defs.as_ref().and_then(|s| s.as_ref().ok()).map(|s| Store::new("slow", &names(s), sel));
    let mut gnss = g_defs.as_ref().and_then(|s| s.as_ref().ok()).map(|s| Store::new("gnss", &names(s), sel));
    let mut home = h_defs.as_ref().and_then(|s| s.as_ref().ok()).map(|s| Store::new("gnss_home", &names(s), sel));
    let ev_defs = vec![("event".to_string(), false), ("arg0".to_string(), true), ("arg1".to_string(), true)];
    let mut events = Store::new("events", &ev_defs, sel);

    // Main history ring: current, previous, previous-but-one.
    let mut hist: [Vec<i64>; 3] = [vec![0; nf], vec![0; nf], vec![0; nf]];
    let mut have_prev = false; // hist[1] and hist[2] hold a valid history
    let mut valid = false;
    let mut last_iter: Option<i64> = None;
    let mut last_time: i64 = -1;
    let mut rollover: i64 = 0;
    let mut last_main_ts: Option<i64> = None; // unwrapped time of the newest delivered main frame
    let mut stamp: u64 = 0; // time stamping slow/event frames
    let mut home_vals = [0i64; 2];
    let mut scratch = vec![0i64; MAX_FIELDS];
    let mut ended = false;
    let mut first_ts: Option<u64> = None;

    let mut c = Cursor { b: bytes, pos, end, eof: false };
    let should_have = |cfg: &Config, i: i64| (i.rem_euclid(cfg.i_interval) + cfg.p_num - 1).rem_euclid(cfg.p_denom) < cfg.p_num;

    while c.pos < c.end {
        let mpos = c.pos;
        let marker = bytes[mpos];
        c.pos += 1;
        if !is_marker(marker) {
            valid = false;
            skip(&mut log, mpos, mpos + 1, "bytes that are not a frame");
            continue;
        }
        let fstart = c.pos;
        c.eof = false;
        // Decode the frame; what it means is decided once its end is known to be sound.
        enum Got {
            Main(bool),
            Slow,
            Gnss,
            Home,
            Event(u8, i64, i64, Option<i64>),
            BadEvent,
            Undefined,
        }
        let got = match marker {
            b'I' | b'P' => {
                let is_i = marker == b'I';
                let skipped = if is_i {
                    0
                } else {
                    match last_iter {
                        None => 0,
                        Some(li) => {
                            let mut k = 0i64;
                            let mut j = li + 1;
                            while !should_have(&cfg, j) && k < cfg.p_denom {
                                k += 1;
                                j += 1;
                            }
                            k
                        }
                    }
                };
                let (cur, rest) = hist.split_at_mut(1);
                let refs = Refs {
                    cfg: &cfg,
                    prev: if have_prev { Some(&rest[0][..]) } else { None },
                    prev2: if have_prev && !is_i { Some(&rest[1][..]) } else { None },
                    motor0,
                    home: home_vals,
                    last_main_time: last_main_ts,
                    skipped,
                };
                parse_frame(&mut c, if is_i { &i_defs } else { &p_defs }, &mut cur[0], &refs);
                Got::Main(is_i)
            }
            b'S' => match &s_defs {
                Some(Ok(d)) => {
                    let refs = Refs {
                        cfg: &cfg,
                        prev: None,
                        prev2: None,
                        motor0: None,
                        home: home_vals,
                        last_main_time: last_main_ts,
                        skipped: 0,
                    };
                    parse_frame(&mut c, d, &mut scratch, &refs);
                    Got::Slow
                }
                _ => Got::Undefined,
            },
            b'G' => match &g_defs {
                Some(Ok(d)) => {
                    let refs = Refs {
                        cfg: &cfg,
                        prev: None,
                        prev2: None,
                        motor0: None,
                        home: home_vals,
                        last_main_time: if have_prev { last_main_ts } else { None },
                        skipped: 0,
                    };
                    parse_frame(&mut c, d, &mut scratch, &refs);
                    Got::Gnss
                }
                _ => Got::Undefined,
            },
            b'H' => match &h_defs {
                Some(Ok(d)) => {
                    let refs = Refs { cfg: &cfg, prev: None, prev2: None, motor0: None, home: home_vals, last_main_time: None, skipped: 0 };
                    parse_frame(&mut c, d, &mut scratch, &refs);
                    Got::Home
                }
                _ => Got::Undefined,
            },
            _ => {
                let code = c.byte();
                match code {
                    event::SYNC_BEEP => Got::Event(code, 0, 0, Some(c.uvb() as i64 + rollover)),
                    event::INFLIGHT_ADJUSTMENT => {
                        let func = c.byte();
                        let v = if func > 127 {
                            let mut w = [0u8; 4];
                            for x in w.iter_mut() {
                                *x = c.byte();
                            }
                            // A float value, kept as its bit pattern.
                            u32::from_le_bytes(w) as i32 as i64
                        } else {
                            c.svb() as i64
                        };
                        Got::Event(code, func as i64, v, None)
                    }
                    event::LOGGING_RESUME => {
                        let it = c.uvb() as i64;
                        let t = c.uvb() as i64 + rollover;
                        Got::Event(code, it, t, Some(t))
                    }
                    event::DISARM | event::IMU_FAILURE => Got::Event(code, c.uvb() as i64, 0, None),
                    event::FLIGHT_MODE => {
                        let a = c.uvb() as i64;
                        let b = c.uvb() as i64;
                        Got::Event(code, a, b, None)
                    }
                    event::LOG_END => {
                        let mut m = [0u8; 11];
                        for x in m.iter_mut() {
                            *x = c.byte();
                        }
                        if &m == b"End of log\0" {
                            c.end = c.pos;
                            Got::Event(code, 0, 0, None)
                        } else {
                            Got::BadEvent
                        }
                    }
                    _ => Got::BadEvent,
                }
            }
        };
        let size = c.pos - fstart;
        let clean_end = !c.eof && c.pos == c.end;
        let looks_complete = (c.pos < c.end && is_marker(bytes[c.pos])) || clean_end;
        if matches!(got, Got::Undefined) {
            valid = false;
            skip(&mut log, mpos, mpos + 1, &format!("{} frame without a field definition", marker as char));
            c.pos = fstart;
            continue;
        }
        if size > MAX_FRAME_LEN || !looks_complete {
            // Corrupt: resynchronise from the byte after the marker.
            valid = false;
            have_prev = false;
            let why = if c.eof { "frame cut by the end of the file" } else { "corrupt frame (not followed by a frame marker)" };
            skip(&mut log, mpos, mpos + 1, why);
            c.end = end;
            c.pos = fstart;
            continue;
        }
        match got {
            Got::Main(is_i) => {
                let cur = &mut hist[0];
                // 64-bit time: a backwards step modulo 2^32 that is a small forward step is a wrap.
                let t32 = cur[time_idx] as u32;
                if last_time >= 0 && t32 < last_time as u32 && t32.wrapping_sub(last_time as u32) < MAX_TIME_JUMP_US as u32 {
                    rollover += 1 << 32;
                }
                let t64 = t32 as i64 + rollover;
                let it = cur[it_idx] as u32 as i64;
                let continuous = match last_iter {
                    None => true,
                    Some(li) => it >= li && it < li + MAX_ITERATION_JUMP && t64 >= last_time && t64 < last_time + MAX_TIME_JUMP_US,
                };
                if is_i {
                    valid = continuous || last_iter.is_none();
                } else if valid && !continuous {
                    valid = false;
                }
                if !valid {
                    have_prev = false;
                    let why = if is_i || continuous {
                        if is_i {
                            "I frame out of sequence (loop iteration or time discontinuous)"
                        } else {
                            "P frame while the main stream is not synchronised"
                        }
                    } else {
                        "P frame out of sequence (loop iteration or time discontinuous)"
                    };
                    skip(&mut log, mpos, c.pos, why);
                    continue;
                }
                last_iter = Some(it);
                last_time = t64;
                last_main_ts = Some(t64);
                stamp = t64.max(0) as u64;
                first_ts.get_or_insert(stamp);
                main.push(stamp, cur);
                // Rotate: after an I frame both references are that frame.
                if is_i {
                    let (a, b) = hist.split_at_mut(1);
                    b[0].copy_from_slice(&a[0]);
                    b[1].copy_from_slice(&a[0]);
                } else {
                    hist.rotate_right(1);
                    // Now hist[1] is the new frame, hist[2] the previous one; hist[0] is scratch.
                }
                have_prev = true;
            }
            Got::Slow => {
                if let Some(s) = slow.as_mut() {
                    s.push(stamp, &scratch);
                }
            }
            Got::Gnss => {
                if let Some(g) = gnss.as_mut() {
                    let ts = g_time.map_or(stamp, |k| scratch[k].max(0) as u64);
                    g.push(ts, &scratch);
                }
            }
            Got::Home => {
                if let Some(ix) = home_idx {
                    home_vals = [scratch[ix[0]], scratch[ix[1]]];
                }
                if let Some(h) = home.as_mut() {
                    h.push(stamp, &scratch);
                }
            }
            Got::Event(code, a, b, own_time) => {
                if code == event::LOGGING_RESUME {
                    // Accept the planned jump of iteration and time.
                    last_iter = Some(a);
                    last_time = b;
                }
                let ts = own_time.map_or(stamp, |t| t.max(0) as u64);
                if code == event::LOGGING_RESUME {
                    stamp = ts;
                }
                events.push(ts, &[code as i64, a, b]);
                let text = match code {
                    event::FLIGHT_MODE => format!("flight mode flags 0x{a:x} (were 0x{b:x})"),
                    event::DISARM => format!("disarm, reason {a}"),
                    event::LOGGING_RESUME => format!("logging resume at iteration {a}"),
                    event::INFLIGHT_ADJUSTMENT => format!("in-flight adjustment {a} = {b}"),
                    event::IMU_FAILURE => format!("IMU failure, code {a}"),
                    _ => event_name(code).to_string(),
                };
                log.messages.push(LoggedMessage { timestamp: ts, level: b'6', tag: Some(code as u16), text });
                if code == event::LOG_END {
                    ended = true;
                }
            }
            Got::BadEvent => {
                // Unknown event: the reference drops it without resynchronising.
                skip(&mut log, mpos, c.pos, "event frame of an unknown type");
            }
            Got::Undefined => {}
        }
    }
    if !ended {
        log.complete = false;
        let at = end;
        log.skipped.push(Skipped { start: at as u64, end: at as u64, reason: "no end-of-log event: the log is cut".into() });
    }
    if !log.skipped.is_empty() {
        log.complete = false;
    }
    for (k, d) in [(Kind::G, &g_defs), (Kind::H, &h_defs), (Kind::S, &s_defs)] {
        if let Some(Err(e)) = d {
            log.info.push((format!("unusable {k:?} frame definition"), Value::Str(e.clone())));
        }
    }
    log.start_timestamp = first_ts.unwrap_or(0);
    log.last_timestamp = last_main_ts.map_or(log.start_timestamp, |t| t.max(0) as u64);
    log.topics.push(main.into_topic());
    for s in [slow, gnss, home].into_iter().flatten() {
        log.topics.push(s.into_topic());
    }
    log.topics.push(events.into_topic());
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variable_byte_codes() {
        let b = [0x96u8, 0x01, 0x03, 0x04, 0xff, 0xff, 0xff, 0xff, 0xff, 0x00];
        let mut c = Cursor { b: &b, pos: 0, end: b.len(), eof: false };
        assert_eq!(c.uvb(), 150);
        assert_eq!(c.svb(), -2); // zig-zag 3 -> -2
        assert_eq!(c.svb(), 2); // zig-zag 4 -> 2
        assert_eq!(c.uvb(), 0); // more than 5 continuation bytes: invalid, 0
        assert_eq!(neg_14bit(5), -5);
        assert_eq!(neg_14bit(0x3fff), 1); // -1 in 14 bits, negated
    }

    #[test]
    fn tag_codes() {
        let mut v = [0i64; 8];
        // tag2_3s32, 2-bit fields: 01 11 10 -> 1, -1, -2
        let b = [0b0001_1110u8];
        tag2_3s32(&mut Cursor { b: &b, pos: 0, end: 1, eof: false }, &mut v);
        assert_eq!(&v[..3], &[1, -1, -2]);
        // 8/16/24-bit: selector 11, types (0, 1, 2) from the low bits
        let b = [0b1110_0100u8, 0xff, 0x34, 0x12, 0x01, 0x00, 0x80];
        tag2_3s32(&mut Cursor { b: &b, pos: 0, end: b.len(), eof: false }, &mut v);
        assert_eq!(&v[..3], &[-1, 0x1234, -(1 << 23) + 1]);
        // tag8_4s16 v2: types 1,1,2,3 -> nibbles 0x7, 0x8(-8), then 8-bit across nibbles, 16-bit
        let b = [0b11_10_01_01u8, 0x78, 0xab, 0xc1, 0x23];
        tag8_4s16(&mut Cursor { b: &b, pos: 0, end: b.len(), eof: false }, &mut v, 2);
        assert_eq!(&v[..4], &[7, -8, sext(0xab, 8) as i64, 0xc123u16 as i16 as i64]);
        // tag8_8svb: header bits 101 -> svb, 0, svb
        let b = [0b101u8, 0x02, 0x03];
        tag8_8svb(&mut Cursor { b: &b, pos: 0, end: b.len(), eof: false }, &mut v, 3);
        assert_eq!(&v[..3], &[1, 0, -2]);
    }

    fn tiny_log(frames: &[u8], end: bool) -> Vec<u8> {
        let mut v = LOG_START.to_vec();
        v.extend_from_slice(
            b"H Data version:2\nH I interval:4\nH P interval:1\nH Field I name:loopIteration,time,x\nH Field I signed:0,0,1\nH Field I predictor:0,0,0\nH Field I encoding:1,1,0\nH Field P predictor:6,2,1\nH Field P encoding:9,0,0\n",
        );
        v.extend_from_slice(frames);
        if end {
            v.extend_from_slice(b"E\xffEnd of log\0");
        }
        v
    }

    #[test]
    fn decodes_i_and_p_frames_with_their_predictors() {
        // I: iter 0, time 1000, x = -3 (zig-zag 5); P: time delta +2 over the straight line, x + 1
        let log = read(&tiny_log(b"I\x00\xe8\x07\x05P\x04\x02P\x00\x01", true), &Selection::all()).unwrap();
        assert!(log.complete, "{:?}", log.skipped);
        let m = log.topic("main", 0).unwrap();
        assert_eq!(m.n_records, 3);
        assert_eq!(m.column("loopIteration"), Some(&Column::U32(vec![0, 1, 2])));
        // straight line: after an I frame prev = prev2 = I, so 1000 + 2; then 2*1002 - 1000 + 0
        assert_eq!(m.column("time"), Some(&Column::U32(vec![1000, 1002, 1004])));
        assert_eq!(m.column("x"), Some(&Column::I32(vec![-3, -2, -3])));
    }

    #[test]
    fn corrupt_frame_resynchronises_at_the_next_i_frame() {
        // The second frame is followed by a byte that is not a marker: it is corrupt, the P after
        // it is not delivered, the next I frame is.
        let log = read(&tiny_log(b"I\x00\xe8\x07\x05P\x04\x02\x99P\x00\x01I\x04\xf0\x07\x00", true), &Selection::all()).unwrap();
        assert!(!log.complete);
        let m = log.topic("main", 0).unwrap();
        assert_eq!(m.column("loopIteration"), Some(&Column::U32(vec![0, 4])));
        assert!(log.skipped.iter().any(|s| s.reason.contains("corrupt")), "{:?}", log.skipped);
    }

    #[test]
    fn a_cut_log_keeps_its_prefix_and_is_not_complete() {
        let full = tiny_log(b"I\x00\xe8\x07\x05P\x04\x02P\x00\x01", false);
        for cut in 0..full.len() {
            let b = &full[..cut];
            match read(b, &Selection::all()) {
                Ok(log) => {
                    assert!(!log.complete);
                    if let Some(m) = log.topic("main", 0) {
                        assert!(m.n_records <= 3);
                    }
                }
                Err(e) => assert!(matches!(e, Error::LogFormat { .. }), "{e}"),
            }
        }
    }

    #[test]
    fn several_logs_are_counted_and_read_by_index() {
        let mut f = tiny_log(b"I\x00\xe8\x07\x05", true);
        f.extend_from_slice(&tiny_log(b"I\x00\xe8\x07\x07P\x04\x02", true));
        assert_eq!(count_logs(&f), 2);
        let l1 = read_index(&f, &Selection::all(), 1).unwrap();
        assert_eq!(l1.topic("main", 0).unwrap().n_records, 2);
        assert!(read_index(&f, &Selection::all(), 2).is_err());
    }

    mod prop {
        use super::*;
        use proptest::prelude::*;

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(256))]
            #[test]
            fn random_bytes_after_a_header_never_panic(body in proptest::collection::vec(any::<u8>(), 0..600)) {
                let f = tiny_log(&body, false);
                let log = read(&f, &Selection::all()).unwrap();
                prop_assert!(!log.complete);
            }

            #[test]
            fn random_bytes_never_panic(body in proptest::collection::vec(any::<u8>(), 0..300)) {
                let mut f = LOG_START.to_vec();
                f.extend_from_slice(&body);
                let _ = read(&f, &Selection::all());
            }
        }
    }
}
