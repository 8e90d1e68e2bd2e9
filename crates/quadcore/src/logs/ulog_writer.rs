//! A PX4 ULog writer: logs with known truth for the simulator and damaged files for tests.
//!
//! Writes file version 1: the header, a flag-bits message (no compatible or incompatible
//! flags), one format per topic (`uint64_t timestamp` first, then the fields in the order
//! given, arrays as `type[n] name`), info, parameters, then the subscriptions and the data
//! section in time order: records, logged strings and dropouts merged by timestamp (records
//! first at equal times, in topic order), with a sync message every `sync_every` records.

use super::ulog::{type_name, HEADER_LEN, MAGIC, MAX_RECORD, SYNC};
use super::{Column, Dropout, LoggedMessage, ScalarType, Value};
use crate::error::{Error, Result};

/// Longest topic, field, info or parameter name accepted (the info key length is one byte).
pub const MAX_NAME: usize = 200;
/// Most topics in one file (subscription ids are u16).
pub const MAX_TOPICS: usize = 65535;

/// One field of a topic: `len == 0` for a scalar, `len = n` for an array `name[0..n]`; the
/// data holds `n_records * max(len, 1)` values, record after record.
#[derive(Debug, Clone)]
pub struct WField {
    pub name: String,
    pub len: usize,
    pub data: Column,
    pub ty: ScalarType,
}

impl WField {
    /// A field whose ULog type follows the column type.
    pub fn new(name: &str, len: usize, data: Column) -> Self {
        let ty = data.scalar_type();
        WField { name: name.to_string(), len, data, ty }
    }

    /// A `bool` field from 0/1 bytes.
    pub fn boolean(name: &str, len: usize, data: Vec<i8>) -> Self {
        WField { name: name.to_string(), len, data: Column::I8(data), ty: ScalarType::Bool }
    }
}

/// One topic instance to write.
#[derive(Debug, Clone)]
pub struct WTopic {
    pub name: String,
    pub instance: u32,
    /// Record times in microseconds, non-decreasing.
    pub timestamps: Vec<u64>,
    pub fields: Vec<WField>,
}

/// Everything a ULog file holds.
#[derive(Debug, Clone)]
pub struct UlogSpec {
    /// Header time in microseconds.
    pub start_timestamp: u64,
    pub topics: Vec<WTopic>,
    /// Initial parameters: `Value::Int` (stored as int32_t) or `Value::Float` (stored as float).
    pub parameters: Vec<(String, Value)>,
    /// Info messages.
    pub info: Vec<(String, Value)>,
    pub messages: Vec<LoggedMessage>,
    pub dropouts: Vec<Dropout>,
    /// A sync message after this many records (0: none).
    pub sync_every: usize,
}

impl UlogSpec {
    /// An empty log starting at `start_timestamp` microseconds.
    pub fn new(start_timestamp: u64) -> Self {
        UlogSpec {
            start_timestamp,
            topics: Vec::new(),
            parameters: Vec::new(),
            info: Vec::new(),
            messages: Vec::new(),
            dropouts: Vec::new(),
            sync_every: 500,
        }
    }

    /// The file's bytes. Every name, size and length is checked before anything is written.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        self.validate()?;
        let mut out = Vec::new();
        out.extend_from_slice(&MAGIC);
        out.push(1);
        out.extend_from_slice(&self.start_timestamp.to_le_bytes());
        debug_assert_eq!(out.len(), HEADER_LEN);
        msg(&mut out, b'B', &[0u8; 40]);
        // One format per topic name (instances share it).
        let mut seen: Vec<&str> = Vec::new();
        for t in &self.topics {
            if seen.contains(&t.name.as_str()) {
                continue;
            }
            seen.push(&t.name);
            let mut f = format!("{}:uint64_t timestamp;", t.name);
            for w in &t.fields {
                if w.len == 0 {
                    f.push_str(&format!("{} {};", type_name(w.ty), w.name));
                } else {
                    f.push_str(&format!("{}[{}] {};", type_name(w.ty), w.len, w.name));
                }
            }
            if f.len() > 65535 {
                return Err(Error::ResourceLimit { what: format!("format text of {}", t.name), requested: f.len(), limit: 65535 });
            }
            msg(&mut out, b'F', f.as_bytes());
        }
        for (k, v) in &self.info {
            let (ty, bytes) = info_value(k, v)?;
            msg(&mut out, b'I', &info_payload(&ty, k, &bytes));
        }
        for (k, v) in &self.parameters {
            let (ty, bytes) = param_value(k, v)?;
            msg(&mut out, b'P', &info_payload(ty, k, &bytes));
        }
        for (i, t) in self.topics.iter().enumerate() {
            let mut p = vec![t.instance as u8];
            p.extend_from_slice(&(i as u16).to_le_bytes());
            p.extend_from_slice(t.name.as_bytes());
            msg(&mut out, b'A', &p);
        }
        // Events in time order: (time, class, topic, index); class 0 record, 1 text, 2 dropout.
        let mut ev: Vec<(u64, u8, usize, usize)> = Vec::new();
        for (i, t) in self.topics.iter().enumerate() {
            ev.extend(t.timestamps.iter().enumerate().map(|(j, &ts)| (ts, 0u8, i, j)));
        }
        ev.extend(self.messages.iter().enumerate().map(|(j, m)| (m.timestamp, 1u8, 0, j)));
        ev.extend(self.dropouts.iter().enumerate().map(|(j, d)| (d.timestamp, 2u8, 0, j)));
        ev.sort();
        let mut n_rec = 0usize;
        let mut rec = Vec::new();
        for (ts, class, ti, j) in ev {
            match class {
                0 => {
                    let t = &self.topics[ti];
                    rec.clear();
                    rec.extend_from_slice(&(ti as u16).to_le_bytes());
                    rec.extend_from_slice(&ts.to_le_bytes());
                    for w in &t.fields {
                        let k = w.len.max(1);
                        for e in j * k..(j + 1) * k {
                            push_value(&mut rec, &w.data, e);
                        }
                    }
                    msg(&mut out, b'D', &rec);
                    n_rec += 1;
                    if self.sync_every > 0 && n_rec.is_multiple_of(self.sync_every) {
                        msg(&mut out, b'S', &SYNC);
                    }
                }
                1 => {
                    let m = &self.messages[j];
                    let mut p = Vec::with_capacity(11 + m.text.len());
                    match m.tag {
                        None => {
                            p.push(m.level);
                            p.extend_from_slice(&ts.to_le_bytes());
                            p.extend_from_slice(m.text.as_bytes());
                            msg(&mut out, b'L', &p);
                        }
                        Some(tag) => {
                            p.push(m.level);
                            p.extend_from_slice(&tag.to_le_bytes());
                            p.extend_from_slice(&ts.to_le_bytes());
                            p.extend_from_slice(m.text.as_bytes());
                            msg(&mut out, b'C', &p);
                        }
                    }
                }
                _ => msg(&mut out, b'O', &self.dropouts[j].duration_ms.to_le_bytes()),
            }
        }
        Ok(out)
    }

    fn validate(&self) -> Result<()> {
        if self.topics.len() > MAX_TOPICS {
            return Err(Error::ResourceLimit { what: "ULog topics".into(), requested: self.topics.len(), limit: MAX_TOPICS });
        }
        for (i, t) in self.topics.iter().enumerate() {
            check_name("topic name", &t.name)?;
            if t.instance > 255 {
                return Err(Error::invalid("instance", t.instance, &format!("an instance number of {} in 0..=255", t.name)));
            }
            if t.timestamps.windows(2).any(|w| w[1] < w[0]) {
                return Err(Error::invalid("timestamps", &t.name, "non-decreasing record times"));
            }
            let n = t.timestamps.len();
            let mut size = 8usize;
            for w in &t.fields {
                check_name("field name", &w.name)?;
                if w.name == "timestamp" {
                    return Err(Error::invalid(
                        "fields",
                        format!("{}.timestamp", t.name),
                        "a field other than timestamp (it is written from the timestamps)",
                    ));
                }
                if t.fields.iter().filter(|x| x.name == w.name).count() > 1 {
                    return Err(Error::invalid("fields", format!("{}.{}", t.name, w.name), "unique field names"));
                }
                if w.len > MAX_RECORD {
                    return Err(Error::ResourceLimit {
                        what: format!("array length of {}.{}", t.name, w.name),
                        requested: w.len,
                        limit: MAX_RECORD,
                    });
                }
                let k = w.len.max(1);
                size = size.saturating_add(k.saturating_mul(w.ty.size()));
                let need = n
                    .checked_mul(k)
                    .ok_or_else(|| Error::shape(&format!("{}.{}", t.name, w.name), "n_records x len values", "an overflowing count"))?;
                if w.data.len() != need {
                    return Err(Error::shape(
                        &format!("{}.{}", t.name, w.name),
                        format!("{n} records x {k} = {need} values"),
                        format!("{} values", w.data.len()),
                    ));
                }
                let col_ok = matches!(
                    (w.ty, &w.data),
                    (ScalarType::Bool | ScalarType::Char | ScalarType::I8, Column::I8(_))
                        | (ScalarType::U8, Column::U8(_))
                        | (ScalarType::I16, Column::I16(_))
                        | (ScalarType::U16, Column::U16(_))
                        | (ScalarType::I32, Column::I32(_))
                        | (ScalarType::U32, Column::U32(_))
                        | (ScalarType::I64, Column::I64(_))
                        | (ScalarType::U64, Column::U64(_))
                        | (ScalarType::F32, Column::F32(_))
                        | (ScalarType::F64, Column::F64(_))
                );
                if !col_ok {
                    return Err(Error::invalid(
                        "fields",
                        format!("{}.{}", t.name, w.name),
                        "a column whose element type matches the field type",
                    ));
                }
            }
            if size > MAX_RECORD {
                return Err(Error::ResourceLimit { what: format!("record of {}", t.name), requested: size, limit: MAX_RECORD });
            }
            for u in &self.topics[..i] {
                if u.name == t.name {
                    let same = u.fields.len() == t.fields.len()
                        && u.fields.iter().zip(&t.fields).all(|(a, b)| a.name == b.name && a.len == b.len && a.ty == b.ty);
                    if !same {
                        return Err(Error::invalid("topics", &t.name, "instances of one topic with the same fields"));
                    }
                    if u.instance == t.instance {
                        return Err(Error::invalid(
                            "topics",
                            format!("{} instance {}", t.name, t.instance),
                            "one entry per topic instance",
                        ));
                    }
                }
            }
        }
        for (k, _) in self.info.iter().chain(self.parameters.iter()) {
            check_name("info or parameter name", k)?;
        }
        for m in &self.messages {
            if m.text.len() > 65535 - 11 {
                return Err(Error::ResourceLimit { what: "logged message length".into(), requested: m.text.len(), limit: 65535 - 11 });
            }
        }
        Ok(())
    }
}

fn check_name(what: &str, s: &str) -> Result<()> {
    if s.is_empty() || s.len() > MAX_NAME || !s.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'_') {
        return Err(Error::invalid(
            what,
            format!("{:?}", s.chars().take(60).collect::<String>()),
            &format!("1 to {MAX_NAME} characters from A-Z, a-z, 0-9 and _"),
        ));
    }
    Ok(())
}

fn msg(out: &mut Vec<u8>, t: u8, p: &[u8]) {
    // Callers bound every payload below 65536 bytes (validate()).
    out.extend_from_slice(&(p.len() as u16).to_le_bytes());
    out.push(t);
    out.extend_from_slice(p);
}

fn info_payload(ty: &str, key: &str, v: &[u8]) -> Vec<u8> {
    let tk = format!("{ty} {key}");
    let mut p = vec![tk.len() as u8];
    p.extend_from_slice(tk.as_bytes());
    p.extend_from_slice(v);
    p
}

fn info_value(key: &str, v: &Value) -> Result<(String, Vec<u8>)> {
    let (ty, b) = match v {
        Value::Str(s) => (format!("char[{}]", s.len()), s.as_bytes().to_vec()),
        Value::Int(i) => match i32::try_from(*i) {
            Ok(x) => ("int32_t".to_string(), x.to_le_bytes().to_vec()),
            Err(_) => ("int64_t".to_string(), i.to_le_bytes().to_vec()),
        },
        Value::UInt(u) => ("uint64_t".to_string(), u.to_le_bytes().to_vec()),
        Value::Float(f) => ("double".to_string(), f.to_le_bytes().to_vec()),
        Value::Bool(b) => ("bool".to_string(), vec![*b as u8]),
        Value::Bytes(b) => (format!("uint8_t[{}]", b.len()), b.clone()),
    };
    if b.len() + ty.len() + key.len() + 2 > 65535 {
        return Err(Error::ResourceLimit {
            what: format!("info value {key}"),
            requested: b.len(),
            limit: 65535 - ty.len() - key.len() - 2,
        });
    }
    Ok((ty, b))
}

fn param_value(key: &str, v: &Value) -> Result<(&'static str, Vec<u8>)> {
    match v {
        Value::Int(i) => match i32::try_from(*i) {
            Ok(x) => Ok(("int32_t", x.to_le_bytes().to_vec())),
            Err(_) => Err(Error::invalid(key, i, "an int32 parameter value")),
        },
        Value::Float(f) if f.is_finite() && f.abs() <= f32::MAX as f64 => Ok(("float", (*f as f32).to_le_bytes().to_vec())),
        other => Err(Error::invalid(key, format!("{other:?}"), "a parameter value: an int32 or a finite float32")),
    }
}

fn push_value(out: &mut Vec<u8>, c: &Column, i: usize) {
    match c {
        Column::I8(v) => out.push(v[i] as u8),
        Column::U8(v) => out.push(v[i]),
        Column::I16(v) => out.extend_from_slice(&v[i].to_le_bytes()),
        Column::U16(v) => out.extend_from_slice(&v[i].to_le_bytes()),
        Column::I32(v) => out.extend_from_slice(&v[i].to_le_bytes()),
        Column::U32(v) => out.extend_from_slice(&v[i].to_le_bytes()),
        Column::I64(v) => out.extend_from_slice(&v[i].to_le_bytes()),
        Column::U64(v) => out.extend_from_slice(&v[i].to_le_bytes()),
        Column::F32(v) => out.extend_from_slice(&v[i].to_le_bytes()),
        Column::F64(v) => out.extend_from_slice(&v[i].to_le_bytes()),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{ulog, Selection};
    use super::*;

    #[test]
    fn trailing_padding_is_accepted_and_dropped() {
        let mut s = UlogSpec::new(0);
        s.topics.push(WTopic {
            name: "t".into(),
            instance: 0,
            timestamps: vec![1, 2, 3],
            fields: vec![WField::boolean("armed", 0, vec![0, 1, 1]), WField::new("_padding0", 7, Column::U8(vec![0; 21]))],
        });
        let log = ulog::read(&s.to_bytes().unwrap(), &Selection::all()).unwrap();
        assert!(log.complete);
        let t = log.topic("t", 0).unwrap();
        assert_eq!(t.columns.iter().map(|c| c.0.as_str()).collect::<Vec<_>>(), ["timestamp", "armed"]);
        assert_eq!(t.column("armed"), Some(&Column::I8(vec![0, 1, 1])));
    }

    #[test]
    fn inconsistent_specs_are_refused() {
        let mut s = UlogSpec::new(0);
        s.topics.push(WTopic { name: "a b".into(), instance: 0, timestamps: vec![1], fields: vec![] });
        assert!(matches!(s.to_bytes(), Err(Error::InvalidParameter { .. })));
        s.topics[0].name = "ab".into();
        s.topics[0].fields.push(WField::new("x", 3, Column::F32(vec![1.0; 2])));
        assert!(matches!(s.to_bytes(), Err(Error::Shape { .. })));
        s.topics[0].fields[0] = WField::new("x", 60000, Column::F32(vec![1.0; 60000]));
        assert!(matches!(s.to_bytes(), Err(Error::ResourceLimit { .. })));
        s.topics[0].fields.clear();
        s.topics[0].timestamps = vec![2, 1];
        assert!(s.to_bytes().is_err());
        s.topics[0].timestamps = vec![1];
        s.parameters.push(("P".into(), Value::Int(1 << 40)));
        assert!(s.to_bytes().is_err());
    }

    #[test]
    fn messages_dropouts_and_tags_round_trip() {
        let mut s = UlogSpec::new(5);
        s.topics.push(WTopic {
            name: "a".into(),
            instance: 2,
            timestamps: vec![10, 20, 30],
            fields: vec![WField::new("v", 0, Column::I16(vec![-1, 2, -3]))],
        });
        s.messages.push(LoggedMessage { timestamp: 15, level: b'4', tag: Some(7), text: "low battery".into() });
        s.dropouts.push(Dropout { timestamp: 20, duration_ms: 40 });
        s.sync_every = 1;
        let log = ulog::read(&s.to_bytes().unwrap(), &Selection::all()).unwrap();
        assert!(log.complete);
        assert_eq!(log.messages, s.messages);
        assert_eq!(log.dropouts, vec![Dropout { timestamp: 20, duration_ms: 40 }]);
        assert_eq!(log.n_sync, 3);
        assert_eq!(log.topic("a", 2).unwrap().column("v"), Some(&Column::I16(vec![-1, 2, -3])));
    }
}
