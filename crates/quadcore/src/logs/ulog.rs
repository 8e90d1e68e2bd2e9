//! PX4 ULog reader (file format of the PX4 developer guide, "ULog File Format", version 1).
//!
//! A ULog file is a 16-byte header (magic `ULog\x01\x12\x35`, file version u8, start time u64
//! in microseconds) followed by messages `{size: u16, type: u8, payload[size]}`, little-endian.
//! The definitions section holds the flag bits ('B', first), formats ('F'), info ('I', 'M'),
//! parameters ('P') and default parameters ('Q'); the data section, from the first
//! subscription ('A') or logged string ('L', 'C') on, holds data ('D'), logged strings,
//! subscriptions and their removal ('R'), synchronisation ('S'), dropouts ('O') and parameter
//! changes ('P'). A file whose flag bits announce appended data (incompatible bit 0) continues
//! at the appended offsets: a message that crosses the next offset is not complete and is
//! skipped, as the logger abandoned it.
//!
//! The decoding follows pyulog's conventions so that scripts port over: nested formats are
//! flattened with `.` (`esc[0].esc_rpm`), arrays expanded as `name[i]`, padding fields at the
//! end of a record (`_padding*`) are dropped, `bool` and `char` columns are `i8`, the topics of
//! a log are sorted by (name, instance) and those without any record are left out.
//!
//! Damage: an impossible message header (unknown type whose successor is not a valid header,
//! zero size, a size below the type's minimum) starts a resynchronisation: the reader looks
//! forward for the next sync message or for the next position holding two consecutive valid
//! headers, and records the bytes in between as skipped. A well-framed message whose content
//! cannot be decoded (data for an unknown subscription, a record of the wrong size, a format
//! that does not parse) is skipped by its size. Every size from the file is compared with the
//! bytes present before it is used; nothing is allocated from a size alone.

use std::collections::HashMap;
use std::rc::Rc;

use super::{
    describe_bytes, Column, Dropout, FieldInfo, Format, Log, LogReader, LoggedMessage, ParamChange, ScalarType, Selection, Skipped, Topic,
    Value,
};
use crate::error::{Error, Result};

/// The 7 magic bytes a ULog file starts with.
pub const MAGIC: [u8; 7] = [0x55, 0x4c, 0x6f, 0x67, 0x01, 0x12, 0x35];
/// Payload of a synchronisation message.
pub const SYNC: [u8; 8] = [0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12];
/// Length of the file header.
pub const HEADER_LEN: usize = 16;
/// Deepest nesting of formats accepted (PX4 nests at most two levels).
pub const MAX_NESTING: usize = 16;
/// Largest record: a data message payload is at most 65535 bytes including the 2-byte id.
pub const MAX_RECORD: usize = 65533;
/// An unknown message type is taken for a newer logger's message (and skipped) only up to this size.
const MAX_UNKNOWN_SIZE: usize = 10000;

/// Reader of PX4 ULog files.
pub struct UlogReader;

impl LogReader for UlogReader {
    fn format(&self) -> Format {
        Format::Ulog
    }

    fn read(&self, bytes: &[u8], selection: &Selection) -> Result<Log> {
        read(bytes, selection)
    }
}

/// Scalar type of a ULog basic type name.
pub fn basic_type(name: &str) -> Option<ScalarType> {
    Some(match name {
        "int8_t" => ScalarType::I8,
        "uint8_t" => ScalarType::U8,
        "int16_t" => ScalarType::I16,
        "uint16_t" => ScalarType::U16,
        "int32_t" => ScalarType::I32,
        "uint32_t" => ScalarType::U32,
        "int64_t" => ScalarType::I64,
        "uint64_t" => ScalarType::U64,
        "float" => ScalarType::F32,
        "double" => ScalarType::F64,
        "bool" => ScalarType::Bool,
        "char" => ScalarType::Char,
        _ => return None,
    })
}

/// ULog type name of a scalar type.
pub fn type_name(t: ScalarType) -> &'static str {
    match t {
        ScalarType::I8 => "int8_t",
        ScalarType::U8 => "uint8_t",
        ScalarType::I16 => "int16_t",
        ScalarType::U16 => "uint16_t",
        ScalarType::I32 => "int32_t",
        ScalarType::U32 => "uint32_t",
        ScalarType::I64 => "int64_t",
        ScalarType::U64 => "uint64_t",
        ScalarType::F32 => "float",
        ScalarType::F64 => "double",
        ScalarType::Bool => "bool",
        ScalarType::Char => "char",
    }
}

/// Text as pyulog decodes it: UTF-8 with invalid bytes dropped.
pub(crate) fn text(b: &[u8]) -> String {
    // Valid UTF-8 (every name and nearly every string of a real log) is one validation and one
    // copy; only damaged text walks its chunks.
    if let Ok(s) = std::str::from_utf8(b) {
        return s.to_owned();
    }
    let mut s = String::with_capacity(b.len());
    for chunk in b.utf8_chunks() {
        s.push_str(chunk.valid());
    }
    s
}

/// Basic type of a ULog type name given as bytes (the names are ASCII).
fn basic_type_bytes(name: &[u8]) -> Option<ScalarType> {
    std::str::from_utf8(name).ok().and_then(basic_type)
}

/// The type of a format field: a basic type or another format, by name.
#[derive(Debug, Clone)]
enum FieldType {
    Basic(ScalarType),
    Nested(String),
}

#[derive(Debug, Clone)]
struct FieldDef {
    ty: FieldType,
    array: Option<usize>,
    name: String,
}

/// Parses the payload of a format message: `name:type name;type[n] name;...`.
///
/// Works on the bytes: a log defines a few hundred formats with thousands of fields, and only
/// the names become strings.
fn parse_format(p: &[u8]) -> std::result::Result<(String, Vec<FieldDef>), String> {
    let colon = p.iter().position(|&c| c == b':');
    let (name_b, body) = match colon {
        Some(i) => (&p[..i], &p[i + 1..]),
        None => return Err(format!("format message without ':' ({:?})", truncate(&text(p)))),
    };
    // Text after a second ':' is not part of the format (as the string form split it).
    let body = body.iter().position(|&c| c == b':').map_or(body, |i| &body[..i]);
    let name = text(name_b);
    if name.is_empty() {
        return Err("format message without a name".into());
    }
    let mut fields = Vec::with_capacity(body.iter().filter(|&&c| c == b';').count());
    for f in body.split(|&c| c == b';') {
        if f.is_empty() {
            continue;
        }
        let mut toks = f.split(|&c| c == b' ');
        let ty = toks.next().unwrap_or(&[]);
        let fname = toks.next().ok_or_else(|| format!("field {:?} of format {name} has no name", truncate(&text(f))))?;
        let fname = text(fname);
        let (ty, array) = match ty.iter().position(|&c| c == b'[') {
            None => (ty, None),
            Some(a) => {
                let b = ty
                    .iter()
                    .position(|&c| c == b']')
                    .filter(|&b| b > a)
                    .ok_or_else(|| format!("field {fname} of format {name}: unclosed array size"))?;
                let digits = &ty[a + 1..b];
                let n: usize =
                    std::str::from_utf8(digits).ok().and_then(|d| d.parse().ok()).filter(|&n| n <= MAX_RECORD).ok_or_else(|| {
                        format!("field {fname} of format {name}: array size {:?} is not an integer in 0..={MAX_RECORD}", text(digits))
                    })?;
                (&ty[..a], Some(n))
            }
        };
        let ty = match basic_type_bytes(ty) {
            Some(t) => FieldType::Basic(t),
            None => FieldType::Nested(text(ty)),
        };
        fields.push(FieldDef { ty, array, name: fname });
    }
    Ok((name, fields))
}

fn truncate(s: &str) -> String {
    s.chars().take(60).collect()
}

/// The flattened record of a format.
#[derive(Debug, Clone)]
struct Layout {
    fields: Vec<FieldInfo>,
    /// Bytes of a record without the trailing padding (the size PX4 writes).
    min_size: usize,
    /// Bytes including the trailing padding (the most a record may hold).
    full_size: usize,
    ts_offset: Option<usize>,
}

struct Formats {
    /// Shared so that walking a nested format clones a pointer, not its field strings.
    defs: HashMap<String, Rc<[FieldDef]>>,
    sizes: HashMap<String, usize>,
    layouts: HashMap<String, Rc<Layout>>,
}

impl Formats {
    fn new() -> Self {
        Formats { defs: HashMap::new(), sizes: HashMap::new(), layouts: HashMap::new() }
    }

    fn insert(&mut self, name: String, fields: Vec<FieldDef>) {
        // A redefinition invalidates what was derived from the old one.
        self.sizes.clear();
        self.layouts.clear();
        self.defs.insert(name, fields.into());
    }

    /// Byte size of format `name`, refused above MAX_RECORD, past MAX_NESTING or on a cycle.
    fn size_of(&mut self, name: &str, depth: usize) -> std::result::Result<usize, String> {
        if let Some(&s) = self.sizes.get(name) {
            return Ok(s);
        }
        if depth > MAX_NESTING {
            return Err(format!("format {name} nests deeper than {MAX_NESTING} levels (or refers to itself)"));
        }
        let defs = self.defs.get(name).cloned().ok_or_else(|| format!("format {name} is not defined"))?;
        let mut total = 0usize;
        for f in defs.iter() {
            let one = match &f.ty {
                FieldType::Basic(t) => t.size(),
                FieldType::Nested(n) => self.size_of(n, depth + 1)?,
            };
            total = total.saturating_add(one.saturating_mul(f.array.unwrap_or(1)));
            if total > MAX_RECORD {
                return Err(format!("format {name} needs more than {MAX_RECORD} bytes, more than a data message can hold"));
            }
        }
        self.sizes.insert(name.to_string(), total);
        Ok(total)
    }

    fn layout(&mut self, name: &str) -> std::result::Result<Rc<Layout>, String> {
        if let Some(l) = self.layouts.get(name) {
            return Ok(l.clone());
        }
        let full_size = self.size_of(name, 0)?;
        let mut fields = Vec::new();
        let mut offset = 0usize;
        self.expand(name, "", &mut fields, &mut offset)?;
        debug_assert_eq!(offset, full_size);
        // pyulog drops padding fields at the end of the flattened record (PX4 does not log them).
        while fields.last().is_some_and(|f: &FieldInfo| f.name.starts_with("_padding")) {
            fields.pop();
        }
        let min_size = fields.last().map(|f| f.offset + f.ty.size()).unwrap_or(0);
        let ts_offset = fields.iter().find(|f| f.name == "timestamp" && f.ty == ScalarType::U64).map(|f| f.offset);
        let l = Rc::new(Layout { fields, min_size, full_size, ts_offset });
        self.layouts.insert(name.to_string(), l.clone());
        Ok(l)
    }

    fn expand(&mut self, name: &str, prefix: &str, out: &mut Vec<FieldInfo>, offset: &mut usize) -> std::result::Result<(), String> {
        let defs = self.defs.get(name).cloned().ok_or_else(|| format!("format {name} is not defined"))?;
        for f in defs.iter() {
            match &f.ty {
                &FieldType::Basic(t) => match f.array {
                    None => {
                        out.push(FieldInfo { name: flat_name(prefix, &f.name, None, ""), ty: t, offset: *offset });
                        *offset += t.size();
                    }
                    Some(n) => {
                        for i in 0..n {
                            out.push(FieldInfo { name: flat_name(prefix, &f.name, Some(i), ""), ty: t, offset: *offset });
                            *offset += t.size();
                        }
                    }
                },
                FieldType::Nested(ty) => {
                    // Sizes were checked by size_of; a zero-size nested type adds no field.
                    if self.size_of(ty, 0)? == 0 {
                        continue;
                    }
                    match f.array {
                        None => self.expand(ty, &flat_name(prefix, &f.name, None, "."), out, offset)?,
                        Some(n) => {
                            for i in 0..n {
                                self.expand(ty, &flat_name(prefix, &f.name, Some(i), "."), out, offset)?;
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

/// `prefix` + `name` + `[index]` + `suffix` in one allocation (a log's layouts hold thousands
/// of flattened names; the formatting machinery costs more than the bytes).
fn flat_name(prefix: &str, name: &str, index: Option<usize>, suffix: &str) -> String {
    let mut s = String::with_capacity(prefix.len() + name.len() + suffix.len() + 8);
    s.push_str(prefix);
    s.push_str(name);
    if let Some(mut i) = index {
        let mut digits = [0u8; 20];
        let mut k = digits.len();
        loop {
            k -= 1;
            digits[k] = b'0' + (i % 10) as u8;
            i /= 10;
            if i == 0 {
                break;
            }
        }
        s.push('[');
        for &d in &digits[k..] {
            s.push(d as char);
        }
        s.push(']');
    }
    s.push_str(suffix);
    s
}

/// Decodes the value of an info or parameter message of ULog type `ty`.
fn decode_value(ty: &[u8], v: &[u8]) -> std::result::Result<Value, String> {
    if ty.starts_with(b"char[") {
        return Ok(Value::Str(text(v)));
    }
    let Some(t) = basic_type_bytes(ty) else {
        return Ok(Value::Bytes(v.to_vec()));
    };
    if v.len() != t.size() {
        return Err(format!("value of type {} has {} bytes, expected {}", text(ty), v.len(), t.size()));
    }
    Ok(match t {
        ScalarType::I8 => Value::Int(v[0] as i8 as i64),
        ScalarType::U8 => Value::Int(v[0] as i64),
        ScalarType::I16 => Value::Int(i16::from_le_bytes([v[0], v[1]]) as i64),
        ScalarType::U16 => Value::Int(u16::from_le_bytes([v[0], v[1]]) as i64),
        ScalarType::I32 => Value::Int(i32::from_le_bytes(arr4(v)) as i64),
        ScalarType::U32 => Value::Int(u32::from_le_bytes(arr4(v)) as i64),
        ScalarType::I64 => Value::Int(i64::from_le_bytes(arr8(v))),
        ScalarType::U64 => Value::UInt(u64::from_le_bytes(arr8(v))),
        ScalarType::F32 => Value::Float(f32::from_le_bytes(arr4(v)) as f64),
        ScalarType::F64 => Value::Float(f64::from_le_bytes(arr8(v))),
        ScalarType::Bool => Value::Bool(v[0] != 0),
        ScalarType::Char => Value::Bytes(v.to_vec()),
    })
}

fn arr4(v: &[u8]) -> [u8; 4] {
    [v[0], v[1], v[2], v[3]]
}

fn arr8(v: &[u8]) -> [u8; 8] {
    [v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7]]
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}

fn u64_at(b: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(arr8(&b[i..i + 8]))
}

/// An info payload `key_len u8, "type key", value` as (key, value).
fn parse_info(p: &[u8]) -> std::result::Result<(String, Value), String> {
    let kl = *p.first().ok_or("empty info message")? as usize;
    if 1 + kl > p.len() {
        return Err(format!("info key of {kl} bytes but only {} present", p.len().saturating_sub(1)));
    }
    // The "type key" bytes are split in place: only the key becomes a String.
    let tk = &p[1..1 + kl];
    let mut it = tk.split(|&c| c == b' ');
    let ty = it.next().unwrap_or(&[]);
    let key = it.next().ok_or_else(|| format!("info key {:?} has no 'type name' form", truncate(&text(tk))))?;
    let v = decode_value(ty, &p[1 + kl..])?;
    Ok((text(key), v))
}

/// Smallest payload of each known message type; `None` for a type ULog does not define.
fn min_payload(t: u8) -> Option<usize> {
    Some(match t {
        b'B' => 40,
        b'F' => 2,
        b'I' => 2,
        b'M' => 3,
        b'P' => 2,
        b'Q' => 3,
        b'A' => 4,
        b'R' => 2,
        b'D' => 2,
        b'L' => 9,
        b'C' => 11,
        b'S' => 8,
        b'O' => 2,
        _ => return None,
    })
}

struct TopicState {
    name: String,
    instance: u32,
    layout: Rc<Layout>,
    // The layout's sizes and timestamp offset (NONE_OFFSET: none) held inline: the walk over
    // the data messages reads them for every record.
    min_size: usize,
    full_size: usize,
    ts_offset: usize,
    selected: bool,
    /// The records of a selected topic (`min_size` bytes each, after the 2-byte id), copied
    /// one after the other while the walk has them in cache, in blocks of `BLOCK_RECORDS`
    /// records: a block is allocated once at its size, so that the records are never moved by
    /// a growing buffer. The price is memory: until its topic is gathered, a record is held
    /// twice (measured peak for every topic of a 40 MB log: 65 MB beside the file vs 38 MB when
    /// only record offsets were kept, for 25 % less time).
    rows: Vec<Vec<u8>>,
    count: usize,
}

impl TopicState {
    /// Appends a record (`min_size` bytes) to the packed rows.
    #[inline(always)]
    fn pack(&mut self, rec: &[u8]) {
        match self.rows.last_mut() {
            Some(block) if block.capacity() - block.len() >= rec.len() => block.extend_from_slice(rec),
            _ => self.new_block(rec),
        }
    }

    #[inline(never)]
    fn new_block(&mut self, rec: &[u8]) {
        let mut block = Vec::with_capacity(BLOCK_RECORDS * self.min_size.max(1));
        block.extend_from_slice(rec);
        self.rows.push(block);
    }
}

struct Reader<'a> {
    b: &'a [u8],
    sel: &'a Selection,
    formats: Formats,
    /// msg_id -> index into topics (u32::MAX: none), as long as the largest id subscribed.
    subs: Vec<u32>,
    topics: Vec<TopicState>,
    by_key: HashMap<(String, u32), usize>,
    log: Log,
    damaged: bool,
    in_data: bool,
    info_idx: HashMap<String, usize>,
    info_multi_idx: HashMap<String, usize>,
}

const NONE: u32 = u32::MAX;
const NONE_OFFSET: usize = usize::MAX;

impl<'a> Reader<'a> {
    fn skip(&mut self, start: usize, end: usize, reason: String, damage: bool) {
        if damage {
            self.damaged = true;
        }
        // Adjacent ranges with the same reason are reported once.
        if let Some(last) = self.log.skipped.last_mut() {
            if last.end == start as u64 && last.reason == reason {
                last.end = end as u64;
                return;
            }
        }
        self.log.skipped.push(Skipped { start: start as u64, end: end as u64, reason });
    }

    /// Size of a valid message header at `q` inside `..end`, or None.
    fn plausible(&self, q: usize, end: usize) -> Option<usize> {
        if q + 3 > end {
            return None;
        }
        let size = u16_at(self.b, q) as usize;
        let t = self.b[q + 2];
        let min = min_payload(t)?;
        if size < min || q + 3 + size > end {
            return None;
        }
        let p = &self.b[q + 3..q + 3 + size];
        match t {
            b'D' => {
                let ti = self.subs.get(u16_at(p, 0) as usize).copied()?;
                if ti == NONE {
                    return None;
                }
                let l = &self.topics[ti as usize].layout;
                let n = size - 2;
                (n >= l.min_size && n <= l.full_size).then_some(size)
            }
            b'S' => (p == SYNC).then_some(size),
            b'L' | b'C' => (b'0'..=b'7').contains(&p[0]).then_some(size),
            b'O' => (size == 2).then_some(size),
            b'R' => (size == 2).then_some(size),
            b'B' => None,
            _ => Some(size),
        }
    }

    /// Two consecutive valid headers at `q` (or one that ends exactly at `end`).
    fn chain(&self, q: usize, end: usize) -> bool {
        match self.plausible(q, end) {
            None => false,
            Some(s) => {
                let next = q + 3 + s;
                next == end || self.plausible(next, end).is_some()
            }
        }
    }

    /// The position to resume at after an impossible header at `p - 1`: the next sync
    /// message, or the next valid pair of headers, or `end`.
    fn resync(&self, p: usize, end: usize) -> usize {
        let mut q = p;
        while q < end {
            if q + 11 <= end && self.b[q + 3..q + 11] == SYNC && self.b[q] == 8 && self.b[q + 1] == 0 && self.b[q + 2] == b'S' {
                return q;
            }
            if self.chain(q, end) {
                return q;
            }
            q += 1;
        }
        end
    }

    fn add_info(&mut self, key: String, v: Value) {
        match self.info_idx.get(&key) {
            Some(&i) => self.log.info[i].1 = v,
            None => {
                self.info_idx.insert(key.clone(), self.log.info.len());
                self.log.info.push((key, v));
            }
        }
    }

    fn add_info_multiple(&mut self, key: String, continued: bool, v: Value) {
        match self.info_multi_idx.get(&key) {
            Some(&i) => {
                let lists = &mut self.log.info_multiple[i].1;
                match lists.last_mut() {
                    Some(last) if continued => last.push(v),
                    _ => lists.push(vec![v]),
                }
            }
            None => {
                self.info_multi_idx.insert(key.clone(), self.log.info_multiple.len());
                self.log.info_multiple.push((key, vec![vec![v]]));
            }
        }
    }

    /// Handles one well-framed message; an Err is a content error (the message is skipped).
    fn message(&mut self, t: u8, p: &[u8]) -> std::result::Result<(), String> {
        match t {
            b'D' => {
                let id = u16_at(p, 0) as usize;
                let ti = self.subs.get(id).copied().unwrap_or(NONE);
                if ti == NONE {
                    return Err(format!("data for subscription id {id}, which no 'A' message defined"));
                }
                let ts = &mut self.topics[ti as usize];
                let n = p.len() - 2;
                if n < ts.layout.min_size || n > ts.layout.full_size {
                    return Err(format!(
                        "record of {} has {n} bytes, its format needs {}{}",
                        ts.name,
                        ts.layout.min_size,
                        if ts.layout.full_size > ts.layout.min_size { format!(" to {}", ts.layout.full_size) } else { String::new() }
                    ));
                }
                ts.count += 1;
                if ts.selected {
                    ts.pack(&p[2..2 + ts.min_size]);
                }
                if let Some(o) = ts.layout.ts_offset {
                    let v = u64_at(p, 2 + o);
                    if v > self.log.last_timestamp {
                        self.log.last_timestamp = v;
                    }
                }
            }
            b'A' => {
                self.in_data = true;
                let multi = p[0] as u32;
                let id = u16_at(p, 1) as usize;
                let name = text(&p[3..]);
                let layout = self.formats.layout(&name).map_err(|e| format!("subscription {id} to {name}: {e}"))?;
                let key = (name.clone(), multi);
                let ti = match self.by_key.get(&key) {
                    Some(&i) => i,
                    None => {
                        let selected = self.sel.wants_topic(&name);
                        let (min_size, full_size, ts_offset) = (layout.min_size, layout.full_size, layout.ts_offset.unwrap_or(NONE_OFFSET));
                        self.topics.push(TopicState {
                            name,
                            instance: multi,
                            layout,
                            min_size,
                            full_size,
                            ts_offset,
                            selected,
                            rows: Vec::new(),
                            count: 0,
                        });
                        self.by_key.insert(key, self.topics.len() - 1);
                        self.topics.len() - 1
                    }
                };
                if id >= self.subs.len() {
                    self.subs.resize(id + 1, NONE);
                }
                self.subs[id] = ti as u32;
            }
            b'R' => {
                let id = u16_at(p, 0) as usize;
                if let Some(s) = self.subs.get_mut(id) {
                    *s = NONE;
                }
            }
            b'L' => {
                self.in_data = true;
                self.log.messages.push(LoggedMessage { timestamp: u64_at(p, 1), level: p[0], tag: None, text: text(&p[9..]) });
            }
            b'C' => {
                self.in_data = true;
                self.log.messages.push(LoggedMessage {
                    timestamp: u64_at(p, 3),
                    level: p[0],
                    tag: Some(u16_at(p, 1)),
                    text: text(&p[11..]),
                });
            }
            b'S' => {
                if p[..8] != SYNC {
                    return Err("sync message without the sync bytes".into());
                }
                self.log.n_sync += 1;
            }
            b'O' => {
                let d = u16_at(p, 0);
                self.log.dropouts.push(Dropout { timestamp: self.log.last_timestamp, duration_ms: d });
            }
            b'F' => {
                let (name, fields) = parse_format(p)?;
                self.formats.insert(name, fields);
            }
            b'I' => {
                let (key, v) = parse_info(p)?;
                self.add_info(key, v);
            }
            b'M' => {
                let (key, v) = parse_info(&p[1..])?;
                self.add_info_multiple(key, p[0] != 0, v);
            }
            b'P' => {
                let (key, v) = parse_info(p)?;
                if self.in_data {
                    self.log.changed_parameters.push(ParamChange { timestamp: self.log.last_timestamp, name: key, value: v });
                } else {
                    self.log.parameters.push((key, v));
                }
            }
            b'Q' => {
                let (key, v) = parse_info(&p[1..])?;
                self.log.default_parameters.push((p[0], key, v));
            }
            b'B' => return Err("flag bits message after the first message".into()),
            _ => unreachable!("only known types reach message()"),
        }
        Ok(())
    }

    /// Reads the messages of `[pos, end)`; returns where reading stopped (a message that
    /// does not fit before `end` starts there).
    fn section(&mut self, mut pos: usize, end: usize) -> usize {
        let b = self.b;
        while pos + 3 <= end {
            let size = u16_at(b, pos) as usize;
            let t = b[pos + 2];
            // Data messages of a known subscription with a record of the right size (nearly
            // every message of a log) go through the tight loop of `walk_data`; anything
            // else, a damaged record included, takes the general path below, which reports it.
            if t == b'D' {
                let next = walk_data(b, pos, end, &self.subs, &mut self.topics, &mut self.log.last_timestamp);
                if next != pos {
                    pos = next;
                    continue;
                }
            }
            let Some(min) = min_payload(t) else {
                // Not a ULog type: a message of a newer logger when it is framed like one.
                let next = pos + 3 + size;
                if size > 0 && size <= MAX_UNKNOWN_SIZE && next <= end && (next == end || self.plausible(next, end).is_some()) {
                    self.skip(pos, next, format!("message of unknown type 0x{t:02x} ({size} bytes)"), false);
                    pos = next;
                } else {
                    let q = self.resync(pos + 1, end);
                    self.skip(
                        pos,
                        q,
                        format!("unreadable bytes (message header type 0x{t:02x}, size {size}); reading resumed at the next valid message"),
                        true,
                    );
                    pos = q;
                }
                continue;
            };
            if size < min {
                let q = self.resync(pos + 1, end);
                self.skip(
                    pos,
                    q,
                    format!(
                        "unreadable bytes ('{}' message of {size} bytes, at least {min} needed); reading resumed at the next valid message",
                        t as char
                    ),
                    true,
                );
                pos = q;
                continue;
            }
            if pos + 3 + size > end {
                return pos;
            }
            let p = &self.b[pos + 3..pos + 3 + size];
            if let Err(reason) = self.message(t, p) {
                self.skip(pos, pos + 3 + size, format!("'{}' message skipped: {reason}", t as char), true);
            }
            pos += 3 + size;
        }
        pos
    }

    fn decode_topics(&mut self) -> Result<()> {
        let sel = self.sel;
        // The topics are consumed: with the format cache dropped, a layout used by a single
        // topic instance moves its field list into the output instead of being copied.
        self.formats = Formats::new();
        let mut topics: Vec<TopicState> = std::mem::take(&mut self.topics).into_iter().filter(|t| t.count > 0).collect();
        topics.sort_by(|x, y| (&x.name, x.instance).cmp(&(&y.name, y.instance)));
        let mut out = Vec::with_capacity(topics.len());
        for ts in topics {
            let want: Option<&Vec<String>> = sel.fields.get(&ts.name);
            if let Some(w) = want {
                for f in w {
                    if !ts.layout.fields.iter().any(|x| &x.name == f) {
                        let names: Vec<&str> = ts.layout.fields.iter().map(|x| x.name.as_str()).take(40).collect();
                        return Err(Error::invalid(
                            "fields",
                            format!("{}.{f}", ts.name),
                            &format!("a field of {}: {}", ts.name, names.join(", ")),
                        ));
                    }
                }
            }
            let mut columns = Vec::new();
            if ts.selected && ts.layout.min_size > 0 {
                let stride = ts.layout.min_size;
                let wanted: Vec<&FieldInfo> = ts
                    .layout
                    .fields
                    .iter()
                    .filter(|f| want.is_none_or(|w| f.name == "timestamp" || w.iter().any(|x| x == &f.name)))
                    .collect();
                // Every record counted for a selected topic was packed: its count is the rows'.
                let mut cols: Vec<Column> = wanted.iter().map(|f| empty_column(f.ty, ts.count)).collect();
                // Each column gathered block by block from the packed records: a block stays
                // in the first cache levels while every column takes its values from it.
                for block in &ts.rows {
                    for (c, f) in cols.iter_mut().zip(&wanted) {
                        gather_into(c, block, stride, f.offset);
                    }
                }
                columns = wanted.iter().map(|f| f.name.clone()).zip(cols).collect();
            }
            let fields = Rc::try_unwrap(ts.layout).map(|l| l.fields).unwrap_or_else(|l| l.fields.clone());
            out.push(Topic { name: ts.name, instance: ts.instance, fields, columns, n_records: ts.count, decoded: ts.selected });
        }
        self.log.topics = out;
        Ok(())
    }
}

/// Walks the well-formed data messages from `pos` on: each is counted for its topic, its
/// record copied to the topic's packed rows when the topic is selected (the message has just
/// been brought into cache to read its header, so the copy is cheap here, and the columns are
/// later gathered from contiguous blocks rather than from records scattered over the file),
/// and the newest timestamp kept in
/// `last_timestamp`. Returns the position of the first message that is not a data message of a
/// known subscription with a record of its layout's size (`pos` itself when the first is not).
/// A separate function so that the loop state lives in registers: a log is tens of thousands
/// of these messages, and this loop is most of the time of reading one.
#[inline(never)]
fn walk_data(b: &[u8], mut pos: usize, end: usize, subs: &[u32], topics: &mut [TopicState], last_timestamp: &mut u64) -> usize {
    // Slices checked once per message (header, then record), so that the loop carries no
    // other bounds checks.
    let b = &b[..end.min(b.len())];
    let mut last = *last_timestamp;
    while let Some(&[s0, s1, t, i0, i1]) = b.get(pos..pos + 5) {
        if t != b'D' {
            break;
        }
        let next = pos + 3 + u16::from_le_bytes([s0, s1]) as usize;
        // None as well for a size below 2 (the range is then reversed).
        let Some(rec) = b.get(pos + 5..next) else { break };
        let ti = subs.get(u16::from_le_bytes([i0, i1]) as usize).copied().unwrap_or(NONE);
        let Some(ts) = topics.get_mut(ti as usize) else { break };
        if rec.len() < ts.min_size || rec.len() > ts.full_size {
            break;
        }
        ts.count += 1;
        if ts.selected {
            ts.pack(&rec[..ts.min_size]);
        }
        if let Some(v) = rec.get(ts.ts_offset..).and_then(|r| r.first_chunk::<8>()) {
            last = last.max(u64::from_le_bytes(*v));
        }
        pos = next;
    }
    *last_timestamp = last;
    pos
}

/// Records per block when gathering columns from a topic's packed records (a block of PX4
/// records, at most a few hundred bytes each, stays in the first cache levels).
const BLOCK_RECORDS: usize = 256;

/// An empty column of type `ty` with room for `n` values.
fn empty_column(ty: ScalarType, n: usize) -> Column {
    match ty {
        ScalarType::I8 | ScalarType::Bool | ScalarType::Char => Column::I8(Vec::with_capacity(n)),
        ScalarType::U8 => Column::U8(Vec::with_capacity(n)),
        ScalarType::I16 => Column::I16(Vec::with_capacity(n)),
        ScalarType::U16 => Column::U16(Vec::with_capacity(n)),
        ScalarType::I32 => Column::I32(Vec::with_capacity(n)),
        ScalarType::U32 => Column::U32(Vec::with_capacity(n)),
        ScalarType::I64 => Column::I64(Vec::with_capacity(n)),
        ScalarType::U64 => Column::U64(Vec::with_capacity(n)),
        ScalarType::F32 => Column::F32(Vec::with_capacity(n)),
        ScalarType::F64 => Column::F64(Vec::with_capacity(n)),
    }
}

fn gather<const N: usize, T>(out: &mut Vec<T>, rows: &[u8], stride: usize, off: usize, f: impl Fn([u8; N]) -> T) {
    out.extend(rows.chunks_exact(stride).map(|r| {
        let mut a = [0u8; N];
        a.copy_from_slice(&r[off..off + N]);
        f(a)
    }));
}

/// Appends to `col` the values of its field (at byte `off`) over the records packed in `rows`
/// (`stride` bytes each); the column's type is the field's.
fn gather_into(col: &mut Column, rows: &[u8], stride: usize, off: usize) {
    match col {
        Column::I8(v) => gather::<1, _>(v, rows, stride, off, |a| a[0] as i8),
        Column::U8(v) => gather::<1, _>(v, rows, stride, off, |a| a[0]),
        Column::I16(v) => gather(v, rows, stride, off, i16::from_le_bytes),
        Column::U16(v) => gather(v, rows, stride, off, u16::from_le_bytes),
        Column::I32(v) => gather(v, rows, stride, off, i32::from_le_bytes),
        Column::U32(v) => gather(v, rows, stride, off, u32::from_le_bytes),
        Column::I64(v) => gather(v, rows, stride, off, i64::from_le_bytes),
        Column::U64(v) => gather(v, rows, stride, off, u64::from_le_bytes),
        Column::F32(v) => gather(v, rows, stride, off, f32::from_le_bytes),
        Column::F64(v) => gather(v, rows, stride, off, f64::from_le_bytes),
    }
}

/// Decodes a ULog file held in `bytes`.
///
/// Fails only when the bytes are not a ULog ([`Error::LogFormat`] naming what was found), when
/// the flag bits announce an incompatible extension this reader does not know (the format
/// requires a reader to refuse those), or when `selection` names a field a topic does not have.
pub fn read(bytes: &[u8], selection: &Selection) -> Result<Log> {
    if !bytes.starts_with(&MAGIC) {
        return Err(Error::LogFormat {
            reason: format!("not a PX4 ULog: expected the magic 55 4c 4f 67 01 12 35 (\"ULog\"), found {}", describe_bytes(bytes)),
            offset: 0,
        });
    }
    let mut log = Log { format: Some(Format::Ulog), n_bytes: bytes.len() as u64, complete: true, ..Log::default() };
    if bytes.len() < HEADER_LEN {
        log.complete = false;
        log.skipped.push(Skipped { start: 0, end: bytes.len() as u64, reason: format!("file cut inside the {HEADER_LEN}-byte header") });
        return Ok(log);
    }
    log.version = bytes[7] as u32;
    log.start_timestamp = u64_at(bytes, 8);
    log.last_timestamp = log.start_timestamp;
    let mut r = Reader {
        b: bytes,
        sel: selection,
        formats: Formats::new(),
        subs: Vec::new(),
        topics: Vec::new(),
        by_key: HashMap::new(),
        log,
        damaged: false,
        in_data: false,
        info_idx: HashMap::new(),
        info_multi_idx: HashMap::new(),
    };
    let len = bytes.len();
    let mut pos = HEADER_LEN;
    // Section ends: the appended-data offsets announced by the flag bits, then the end of file.
    let mut ends: Vec<usize> = Vec::new();
    if pos + 3 <= len && bytes[pos + 2] == b'B' {
        let size = u16_at(bytes, pos) as usize;
        if size >= 40 && pos + 3 + size <= len {
            let p = &bytes[pos + 3..pos + 3 + size];
            let incompat = &p[8..16];
            if incompat[0] & !1 != 0 || incompat[1..].iter().any(|&x| x != 0) {
                let hex: Vec<String> = incompat.iter().map(|x| format!("{x:02x}")).collect();
                return Err(Error::LogFormat {
                    reason: format!(
                        "PX4 ULog with incompatible flags {} this reader does not know (only bit 0, appended data, is defined)",
                        hex.join(" ")
                    ),
                    offset: (pos + 3 + 8) as u64,
                });
            }
            if incompat[0] & 1 != 0 {
                let mut offs: Vec<u64> = (0..3).map(|k| u64_at(p, 16 + 8 * k)).collect();
                while offs.last() == Some(&0) {
                    offs.pop();
                }
                let mut last = pos + 3 + size;
                for o in offs {
                    if o < last as u64 || o > len as u64 {
                        r.skip(
                            len,
                            len,
                            format!("appended data announced at byte {o}, outside the readable range {last}..={len}: the file was cut or the flags are damaged"),
                            true,
                        );
                        break;
                    }
                    ends.push(o as usize);
                    last = o as usize;
                }
            }
            pos += 3 + size;
        } else if pos + 3 + size > len {
            r.skip(pos, len, format!("message cut by the end of the file ({} bytes needed, {} present)", size + 3, len - pos), true);
            pos = len;
        }
    }
    ends.push(len);
    for (k, &end) in ends.iter().enumerate() {
        let stop = r.section(pos, end);
        if stop < end {
            if k + 1 == ends.len() {
                let need = if stop + 3 <= len {
                    format!("{} bytes needed", u16_at(bytes, stop) as usize + 3)
                } else {
                    "header of 3 bytes".to_string()
                };
                r.skip(stop, end, format!("message cut by the end of the file ({need}, {} present)", end - stop), true);
            } else {
                r.skip(stop, end, format!("message abandoned before the appended data at byte {end}"), false);
            }
        }
        pos = end;
    }
    r.decode_topics()?;
    r.log.complete = !r.damaged;
    Ok(r.log)
}

#[cfg(test)]
mod tests {
    use super::super::ulog_writer::{UlogSpec, WField, WTopic};
    use super::*;

    fn spec() -> UlogSpec {
        let n = 50;
        let t: Vec<u64> = (0..n).map(|i| 1_000_000 + 4000 * i as u64).collect();
        let mut s = UlogSpec::new(999_000);
        s.topics.push(WTopic {
            name: "vehicle_angular_velocity".into(),
            instance: 0,
            timestamps: t.clone(),
            fields: vec![WField::new("xyz", 3, Column::F32((0..3 * n).map(|i| i as f32 * 0.5).collect()))],
        });
        s.topics.push(WTopic {
            name: "sensor_baro".into(),
            instance: 1,
            timestamps: t.iter().step_by(5).copied().collect(),
            fields: vec![
                WField::new("pressure", 0, Column::F64((0..10).map(|i| 1e5 + i as f64).collect())),
                WField::new("id", 0, Column::U32((0..10).collect())),
            ],
        });
        s.parameters.push(("MC_ROLLRATE_P".into(), Value::Float(0.15f32 as f64)));
        s.parameters.push(("SYS_AUTOSTART".into(), Value::Int(4001)));
        s.info.push(("sys_name".into(), Value::Str("PX4".into())));
        s.info.push(("ver_sw_release".into(), Value::Int(0x010d0000)));
        s.messages.push(LoggedMessage { timestamp: 1_100_000, level: b'6', tag: None, text: "Takeoff detected".into() });
        s
    }

    #[test]
    fn written_log_reads_back_exactly() {
        let s = spec();
        let b = s.to_bytes().unwrap();
        let log = read(&b, &Selection::all()).unwrap();
        assert!(log.complete, "{:?}", log.skipped);
        assert_eq!(log.start_timestamp, 999_000);
        assert_eq!(log.topics.len(), 2);
        let baro = log.topic("sensor_baro", 1).unwrap();
        assert_eq!(baro.column("pressure"), Some(&Column::F64((0..10).map(|i| 1e5 + i as f64).collect())));
        assert_eq!(baro.column("timestamp"), Some(&Column::U64((0..10).map(|i| 1_000_000 + 20_000 * i).collect())));
        let av = log.topic("vehicle_angular_velocity", 0).unwrap();
        assert_eq!(av.column("xyz[1]"), Some(&Column::F32((0..50).map(|i| (3 * i + 1) as f32 * 0.5).collect())));
        assert_eq!(log.parameters[0], ("MC_ROLLRATE_P".to_string(), Value::Float(0.15f32 as f64)));
        assert_eq!(log.info[0].1, Value::Str("PX4".into()));
        assert_eq!(log.messages[0].text, "Takeoff detected");
        assert_eq!(log.last_timestamp, 1_000_000 + 4000 * 49);
    }

    #[test]
    fn records_spanning_many_packing_blocks_read_back_in_order() {
        // More records than one packing block holds, the last block partly filled, two
        // instances interleaved record by record.
        let n = 3 * BLOCK_RECORDS + 17;
        let t: Vec<u64> = (0..n).map(|i| 1_000 + 1_000 * i as u64).collect();
        let x = |k: f32| Column::F32((0..n).map(|i| k * i as f32).collect());
        let id = |k: u32| Column::U32((0..n as u32).map(|i| k * i).collect());
        let mut s = UlogSpec::new(0);
        for (inst, k) in [(0u32, 1u32), (1, 3)] {
            s.topics.push(WTopic {
                name: "sensor_gyro".into(),
                instance: inst,
                timestamps: t.clone(),
                fields: vec![WField::new("x", 0, x(k as f32)), WField::new("id", 0, id(k))],
            });
        }
        let b = s.to_bytes().unwrap();
        let mut only_id = Selection { topics: Some(vec!["sensor_gyro".into()]), ..Selection::default() };
        only_id.fields.insert("sensor_gyro".into(), vec!["id".into()]);
        for (sel, with_x) in [(Selection::all(), true), (only_id, false)] {
            let log = read(&b, &sel).unwrap();
            assert!(log.complete, "{:?}", log.skipped);
            for (inst, k) in [(0u32, 1u32), (1, 3)] {
                let g = log.topic("sensor_gyro", inst).unwrap();
                assert_eq!(g.n_records, n);
                assert_eq!(g.column("timestamp"), Some(&Column::U64(t.clone())));
                assert_eq!(g.column("id"), Some(&id(k)));
                let want_x = with_x.then(|| x(k as f32));
                assert_eq!(g.column("x"), want_x.as_ref());
            }
        }
    }

    #[test]
    fn selection_decodes_only_what_is_named() {
        let b = spec().to_bytes().unwrap();
        let mut sel = Selection { topics: Some(vec!["sensor_baro".into()]), ..Selection::default() };
        sel.fields.insert("sensor_baro".into(), vec!["id".into()]);
        let log = read(&b, &sel).unwrap();
        let baro = log.topic("sensor_baro", 1).unwrap();
        let names: Vec<&str> = baro.columns.iter().map(|c| c.0.as_str()).collect();
        assert_eq!(names, ["timestamp", "id"]);
        let av = log.topic("vehicle_angular_velocity", 0).unwrap();
        assert!(!av.decoded && av.columns.is_empty() && av.n_records == 50);
        sel.fields.insert("sensor_baro".into(), vec!["nope".into()]);
        assert!(matches!(read(&b, &sel), Err(Error::InvalidParameter { .. })));
    }

    #[test]
    fn truncated_log_returns_its_prefix() {
        let b = spec().to_bytes().unwrap();
        let full = read(&b, &Selection::all()).unwrap();
        let n = full.topic("vehicle_angular_velocity", 0).unwrap().n_records;
        let cut = read(&b[..b.len() - 5], &Selection::all()).unwrap();
        assert!(!cut.complete);
        assert_eq!(cut.skipped.last().unwrap().end, (b.len() - 5) as u64);
        assert_eq!(cut.topic("vehicle_angular_velocity", 0).unwrap().n_records, n - 1);
    }

    #[test]
    fn garbage_in_the_data_is_skipped_and_reading_resumes() {
        let s = spec();
        let b = s.to_bytes().unwrap();
        let full = read(&b, &Selection::all()).unwrap();
        // Overwrite 40 bytes in the middle of the data with zeros (type 0 = impossible).
        let mut d = b.clone();
        let mid = d.len() / 2;
        for x in &mut d[mid..mid + 40] {
            *x = 0;
        }
        let log = read(&d, &Selection::all()).unwrap();
        assert!(!log.complete);
        assert!(log.skipped.iter().any(|s| s.start as usize <= mid + 40 && s.end as usize >= mid), "{:?}", log.skipped);
        let (a, f) = (log.topic("vehicle_angular_velocity", 0).unwrap(), full.topic("vehicle_angular_velocity", 0).unwrap());
        assert!(a.n_records < f.n_records && a.n_records + 5 >= f.n_records, "{} of {}", a.n_records, f.n_records);
    }

    #[test]
    fn recursive_or_huge_formats_are_refused_without_allocating() {
        let mut f = Formats::new();
        f.insert("a".into(), parse_format(b"a:b x;").unwrap().1);
        f.insert("b".into(), parse_format(b"b:a y;").unwrap().1);
        assert!(f.layout("a").unwrap_err().contains("nests deeper"));
        f.insert("big".into(), parse_format(b"big:c[60000] x;").unwrap().1);
        f.insert("c".into(), parse_format(b"c:double[60000] y;").unwrap().1);
        assert!(f.layout("big").unwrap_err().contains("more than"));
        f.insert("e".into(), vec![]);
        f.insert("z".into(), parse_format(b"z:e[60000] x;e[60000] w;uint8_t k;").unwrap().1);
        assert_eq!(f.layout("z").unwrap().fields.len(), 1);
        assert!(parse_format(b"q:float[99999999999] x;").is_err());
    }

    #[test]
    fn flattened_names_match_the_pyulog_spelling() {
        assert_eq!(flat_name("", "x", None, ""), "x");
        assert_eq!(flat_name("esc[3].", "esc_rpm", None, ""), "esc[3].esc_rpm");
        assert_eq!(flat_name("a.", "xyz", Some(0), ""), "a.xyz[0]");
        assert_eq!(flat_name("", "esc", Some(10), "."), "esc[10].");
        assert_eq!(flat_name("", "v", Some(65532), ""), "v[65532]");
    }

    #[test]
    fn not_a_ulog_names_magic_and_found_bytes() {
        let e = read(b"PK\x03\x04zipzip", &Selection::all()).unwrap_err().to_string();
        assert!(e.contains("55 4c 4f 67") && e.contains("50 4b 03 04"), "{e}");
        let short = read(&MAGIC, &Selection::all()).unwrap();
        assert!(!short.complete && short.topics.is_empty());
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
        #[test]
        fn random_bytes_never_panic(tail in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600), cut in 0usize..2000) {
            // A valid header and definitions followed by random bytes, and a valid log cut anywhere.
            let b = spec().to_bytes().unwrap();
            let mut d = b[..b.len().min(300)].to_vec();
            d.extend_from_slice(&tail);
            let _ = read(&d, &Selection::all());
            let mut raw = MAGIC.to_vec();
            raw.extend_from_slice(&tail);
            let _ = read(&raw, &Selection::all());
            let c = cut.min(b.len());
            let r = read(&b[..c], &Selection::all());
            if c >= MAGIC.len() {
                // The decode of a cut file is the prefix of the full decode.
                let log = r.unwrap();
                let full = read(&b, &Selection::all()).unwrap();
                for t in &log.topics {
                    let ft = full.topic(&t.name, t.instance).unwrap();
                    for (name, col) in &t.columns {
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
        fn flipped_bytes_never_panic(idx in proptest::collection::vec(0usize..100_000, 1..8), val in proptest::prelude::any::<u8>()) {
            let mut b = spec().to_bytes().unwrap();
            let n = b.len();
            for i in idx {
                b[HEADER_LEN + i % (n - HEADER_LEN)] ^= val | 1;
            }
            let _ = read(&b, &Selection::all());
        }
    }
}
