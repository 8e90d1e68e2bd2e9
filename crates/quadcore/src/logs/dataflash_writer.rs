//! A DataFlash `.bin` writer: logs with known truth for the simulator and damaged files for tests.
//!
//! Writes what ArduPilot writes at the start of a log: the FMT of FMT, the FMTs of UNIT, MULT,
//! FMTU, PARM and MSG, the UNIT and MULT tables, then per message its FMT and FMTU, the
//! parameters (PARM at `start_timestamp`), and the records and text messages (MSG) merged in
//! time order (records first at equal times, in message order). Every message has `TimeUS`
//! (uint64, microseconds) as its first field, written from its timestamps.
//!
//! Values are given as the reader returns them: the scaled letters `c`, `C`, `e`, `E` (stored
//! in hundredths) and `L` (stored in 1e-7) and the half float `g` take float64 values in the
//! physical unit and are rounded to the stored integer (refused when it does not fit); every
//! other numeric letter takes the column of its own type; `n`, `N`, `Z` take text.

use std::collections::HashMap;

use super::dataflash::{kind, Def, Kind, FMT_ID, FMT_LEN, HEAD, MAX_FIELDS, MAX_LABELS};
use super::{Column, ScalarType};
use crate::error::{Error, Result};

/// Most message types in one file (ids 0..=255 minus FMT and the writer's own).
pub const MAX_MESSAGES: usize = 240;

/// The values of one field.
#[derive(Debug, Clone)]
pub enum WData {
    Num(Column),
    Text(Vec<String>),
}

/// One field of a message: its label, type letter, values (one per record; 32 per record for
/// the `a` arrays) and optionally its unit and multiplier (written as FMTU/UNIT/MULT).
#[derive(Debug, Clone)]
pub struct WDfField {
    pub name: String,
    pub letter: u8,
    pub data: WData,
    pub unit: Option<String>,
    pub multiplier: Option<f64>,
}

/// One message type to write.
#[derive(Debug, Clone)]
pub struct WDfMessage {
    pub name: String,
    /// Record times in microseconds (the `TimeUS` field), non-decreasing.
    pub timestamps: Vec<u64>,
    pub fields: Vec<WDfField>,
}

/// Everything a DataFlash file written by quadid holds.
#[derive(Debug, Clone, Default)]
pub struct DataFlashSpec {
    pub start_timestamp: u64,
    pub messages: Vec<WDfMessage>,
    /// Parameters (stored as float32).
    pub parameters: Vec<(String, f64)>,
    /// Text messages (timestamp in microseconds, text of at most 64 bytes).
    pub texts: Vec<(u64, String)>,
}

// Ids of the writer's own messages.
const ID_UNIT: u8 = 177;
const ID_FMTU: u8 = 178;
const ID_MULT: u8 = 179;
const ID_PARM: u8 = 129;
const ID_MSG: u8 = 130;
const RESERVED: [&str; 6] = ["FMT", "UNIT", "FMTU", "MULT", "PARM", "MSG"];
/// Characters used as unit and multiplier ids.
const IDS: &[u8] = b"abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";

fn fixed(out: &mut Vec<u8>, s: &str, n: usize) {
    let b = s.as_bytes();
    out.extend_from_slice(&b[..b.len().min(n)]);
    out.extend(std::iter::repeat_n(0u8, n.saturating_sub(b.len())));
}

fn fmt(out: &mut Vec<u8>, id: u8, len: usize, name: &str, format: &str, labels: &str) {
    out.extend_from_slice(&HEAD);
    out.push(FMT_ID);
    out.push(id);
    out.push(len as u8);
    fixed(out, name, 4);
    fixed(out, format, 16);
    fixed(out, labels, 64);
}

fn check_name(what: &str, s: &str, max: usize) -> Result<()> {
    if s.is_empty() || s.len() > max || !s.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'_') {
        return Err(Error::invalid(
            what,
            format!("{:?}", s.chars().take(60).collect::<String>()),
            &format!("1 to {max} characters from A-Z, a-z, 0-9 and _"),
        ));
    }
    Ok(())
}

fn column_fits(k: Kind, c: &Column) -> bool {
    match (k, c) {
        (Kind::Scaled(..) | Kind::Half, Column::F64(_)) => true,
        (Kind::Array16, Column::I16(_)) => true,
        (Kind::Plain(t), c) => matches!(
            (t, c),
            (ScalarType::I8, Column::I8(_))
                | (ScalarType::U8, Column::U8(_))
                | (ScalarType::I16, Column::I16(_))
                | (ScalarType::U16, Column::U16(_))
                | (ScalarType::I32, Column::I32(_))
                | (ScalarType::U32, Column::U32(_))
                | (ScalarType::I64, Column::I64(_))
                | (ScalarType::U64, Column::U64(_))
                | (ScalarType::F32, Column::F32(_))
                | (ScalarType::F64, Column::F64(_))
        ),
        _ => false,
    }
}

/// f64 to IEEE binary16, rounding to nearest even (finite inputs with |x| <= 65504 only:
/// checked by the caller). Rounded once from f64, as numpy's float64 -> float16.
fn f64_to_half(x: f64) -> u16 {
    let sign: u16 = if x.is_sign_negative() { 0x8000 } else { 0 };
    let a = x.abs();
    if a == 0.0 {
        return sign;
    }
    if a < 6.103_515_625e-5 {
        // Subnormal half: units of 2^-24 (a value rounding up to 2^-14 becomes the smallest normal).
        let m = (a * 16_777_216.0).round_ties_even() as u16;
        return sign | m;
    }
    let mut e = a.log2().floor() as i32;
    // log2 may be off by one near powers of two.
    if 2f64.powi(e) > a {
        e -= 1;
    } else if 2f64.powi(e + 1) <= a {
        e += 1;
    }
    let mut m = ((a / 2f64.powi(e) - 1.0) * 1024.0).round_ties_even() as u32;
    if m == 1024 {
        m = 0;
        e += 1;
    }
    sign | (((e + 15) as u16) << 10) | m as u16
}

impl DataFlashSpec {
    fn validate(&self) -> Result<()> {
        if self.messages.len() > MAX_MESSAGES {
            return Err(Error::ResourceLimit {
                what: "DataFlash message types".into(),
                requested: self.messages.len(),
                limit: MAX_MESSAGES,
            });
        }
        for (i, m) in self.messages.iter().enumerate() {
            check_name("message name", &m.name, 4)?;
            if RESERVED.contains(&m.name.as_str()) || self.messages[..i].iter().any(|x| x.name == m.name) {
                return Err(Error::invalid(
                    "messages",
                    &m.name,
                    "a message name not used twice and not one of FMT, UNIT, FMTU, MULT, PARM, MSG",
                ));
            }
            if m.fields.len() + 1 > MAX_FIELDS {
                return Err(Error::ResourceLimit {
                    what: format!("fields of {}", m.name),
                    requested: m.fields.len() + 1,
                    limit: MAX_FIELDS,
                });
            }
            if m.timestamps.windows(2).any(|w| w[1] < w[0]) {
                return Err(Error::invalid("timestamps", &m.name, "non-decreasing record times"));
            }
            let labels: Vec<&str> = std::iter::once("TimeUS").chain(m.fields.iter().map(|f| f.name.as_str())).collect();
            let joined = labels.join(",");
            if joined.len() > MAX_LABELS {
                return Err(Error::ResourceLimit { what: format!("label text of {}", m.name), requested: joined.len(), limit: MAX_LABELS });
            }
            let n = m.timestamps.len();
            let mut len = 3 + 8;
            for (j, f) in m.fields.iter().enumerate() {
                let what = format!("{}.{}", m.name, f.name);
                check_name("field name", &f.name, 60)?;
                if f.name == "TimeUS" || f.name == "timestamp" || m.fields[..j].iter().any(|x| x.name == f.name) {
                    return Err(Error::invalid("fields", &what, "a unique field name other than TimeUS and timestamp"));
                }
                let k =
                    kind(f.letter).ok_or_else(|| Error::invalid("letter", &what, "a DataFlash type letter of bBhHiIqQfdgnNZacCeELM"))?;
                len += k.size();
                let per = if k == Kind::Array16 { 32 } else { 1 };
                match (&f.data, k) {
                    (WData::Text(v), Kind::Text(max)) => {
                        if v.len() != n {
                            return Err(Error::shape(&what, format!("{n} values"), format!("{} values", v.len())));
                        }
                        if let Some(s) = v.iter().find(|s| s.len() > max || s.contains('\0')) {
                            return Err(Error::invalid(
                                &what,
                                format!("{:?}", s.chars().take(40).collect::<String>()),
                                &format!("texts of at most {max} bytes without NUL"),
                            ));
                        }
                    }
                    (WData::Num(c), k) if column_fits(k, c) => {
                        if c.len() != n * per {
                            return Err(Error::shape(
                                &what,
                                format!("{n} records x {per} = {} values", n * per),
                                format!("{} values", c.len()),
                            ));
                        }
                        if let (Column::F64(v), Kind::Scaled(t, d)) = (c, k) {
                            let (lo, hi) = match t {
                                ScalarType::I16 => (i16::MIN as f64, i16::MAX as f64),
                                ScalarType::U16 => (0.0, u16::MAX as f64),
                                ScalarType::I32 => (i32::MIN as f64, i32::MAX as f64),
                                _ => (0.0, u32::MAX as f64),
                            };
                            if let Some(x) = v.iter().find(|x| !(x.is_finite() && ((*x * d).round() >= lo) && ((*x * d).round() <= hi))) {
                                return Err(Error::invalid(
                                    &what,
                                    x,
                                    &format!("finite values whose stored integer (value x {d}) lies in {lo}..={hi}"),
                                ));
                            }
                        }
                        if let (Column::F64(v), Kind::Half) = (c, k) {
                            if let Some(x) = v.iter().find(|x| !(x.is_finite() && x.abs() <= 65504.0)) {
                                return Err(Error::invalid(&what, x, "finite values within the float16 range (|x| <= 65504)"));
                            }
                        }
                    }
                    _ => return Err(Error::invalid("fields", &what, &format!("values of the type letter {:?}", f.letter as char))),
                }
                if let Some(u) = &f.unit {
                    if u.is_empty() || u.len() > 64 || u.contains('\0') {
                        return Err(Error::invalid("unit", &what, "a unit of 1 to 64 bytes"));
                    }
                }
                if let Some(x) = f.multiplier {
                    if !x.is_finite() {
                        return Err(Error::invalid("multiplier", &what, "a finite multiplier"));
                    }
                }
            }
            if len > 255 {
                return Err(Error::ResourceLimit { what: format!("record of {}", m.name), requested: len, limit: 255 });
            }
            let fmt: String = std::iter::once('Q').chain(m.fields.iter().map(|f| f.letter as char)).collect();
            Def::new(&m.name, len, &fmt, &joined, true).map_err(|e| Error::invalid("messages", &m.name, &e))?;
        }
        for (k, v) in &self.parameters {
            check_name("parameter name", k, 16)?;
            if !(v.is_finite() && v.abs() <= f32::MAX as f64) {
                return Err(Error::invalid(k, v, "a finite float32 parameter value"));
            }
        }
        for (_, t) in &self.texts {
            if t.len() > 64 || t.contains('\0') {
                return Err(Error::invalid(
                    "texts",
                    format!("{:?}", t.chars().take(40).collect::<String>()),
                    "texts of at most 64 bytes without NUL",
                ));
            }
        }
        let units: std::collections::BTreeSet<&str> =
            self.messages.iter().flat_map(|m| m.fields.iter().filter_map(|f| f.unit.as_deref())).collect();
        if units.len() > IDS.len() {
            return Err(Error::ResourceLimit { what: "distinct units".into(), requested: units.len(), limit: IDS.len() });
        }
        let mut mults: Vec<f64> = Vec::new();
        for f in self.messages.iter().flat_map(|m| m.fields.iter()) {
            if let Some(x) = f.multiplier {
                if !mults.contains(&x) {
                    mults.push(x);
                }
            }
        }
        if mults.len() > IDS.len() {
            return Err(Error::ResourceLimit { what: "distinct multipliers".into(), requested: mults.len(), limit: IDS.len() });
        }
        Ok(())
    }

    /// The file's bytes. Every name, size and value is checked before anything is written.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        self.validate()?;
        let mut out = Vec::new();
        fmt(&mut out, FMT_ID, FMT_LEN, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
        fmt(&mut out, ID_UNIT, 3 + 8 + 1 + 64, "UNIT", "QbZ", "TimeUS,Id,Label");
        fmt(&mut out, ID_MULT, 3 + 8 + 1 + 8, "MULT", "Qbd", "TimeUS,Id,Mult");
        fmt(&mut out, ID_FMTU, 3 + 8 + 1 + 16 + 16, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds");
        fmt(&mut out, ID_PARM, 3 + 8 + 16 + 4, "PARM", "QNf", "TimeUS,Name,Value");
        fmt(&mut out, ID_MSG, 3 + 8 + 64, "MSG", "QZ", "TimeUS,Message");
        let t0 = self.start_timestamp;
        let mut unit_id: HashMap<&str, u8> = HashMap::new();
        let mut mult_id: Vec<(f64, u8)> = Vec::new();
        for f in self.messages.iter().flat_map(|m| m.fields.iter()) {
            if let Some(u) = f.unit.as_deref() {
                if !unit_id.contains_key(u) {
                    let id = IDS[unit_id.len()];
                    unit_id.insert(u, id);
                    out.extend_from_slice(&HEAD);
                    out.push(ID_UNIT);
                    out.extend_from_slice(&t0.to_le_bytes());
                    out.push(id);
                    fixed(&mut out, u, 64);
                }
            }
            if let Some(x) = f.multiplier {
                if !mult_id.iter().any(|(v, _)| *v == x) {
                    let id = IDS[mult_id.len()];
                    mult_id.push((x, id));
                    out.extend_from_slice(&HEAD);
                    out.push(ID_MULT);
                    out.extend_from_slice(&t0.to_le_bytes());
                    out.push(id);
                    out.extend_from_slice(&x.to_le_bytes());
                }
            }
        }
        // Message ids: 1, 2, ... skipping the writer's own.
        let mut ids = Vec::with_capacity(self.messages.len());
        let mut next = 1u8;
        for m in &self.messages {
            while [FMT_ID, ID_UNIT, ID_FMTU, ID_MULT, ID_PARM, ID_MSG].contains(&next) {
                next += 1;
            }
            ids.push(next);
            let len = 3 + 8 + m.fields.iter().map(|f| kind(f.letter).map(|k| k.size()).unwrap_or(0)).sum::<usize>();
            let format: String = std::iter::once('Q').chain(m.fields.iter().map(|f| f.letter as char)).collect();
            let labels: Vec<&str> = std::iter::once("TimeUS").chain(m.fields.iter().map(|f| f.name.as_str())).collect();
            fmt(&mut out, next, len, &m.name, &format, &labels.join(","));
            if m.fields.iter().any(|f| f.unit.is_some() || f.multiplier.is_some()) {
                let u: String = std::iter::once('-')
                    .chain(m.fields.iter().map(|f| f.unit.as_deref().and_then(|u| unit_id.get(u)).map(|&c| c as char).unwrap_or('-')))
                    .collect();
                let mu: String =
                    std::iter::once('-')
                        .chain(m.fields.iter().map(|f| {
                            f.multiplier.and_then(|x| mult_id.iter().find(|(v, _)| *v == x)).map(|(_, c)| *c as char).unwrap_or('-')
                        }))
                        .collect();
                out.extend_from_slice(&HEAD);
                out.push(ID_FMTU);
                out.extend_from_slice(&t0.to_le_bytes());
                out.push(next);
                fixed(&mut out, &u, 16);
                fixed(&mut out, &mu, 16);
            }
            next += 1;
        }
        for (k, v) in &self.parameters {
            out.extend_from_slice(&HEAD);
            out.push(ID_PARM);
            out.extend_from_slice(&t0.to_le_bytes());
            fixed(&mut out, k, 16);
            out.extend_from_slice(&(*v as f32).to_le_bytes());
        }
        // Events in time order: (time, class, message, record); class 0 record, 1 text.
        let mut ev: Vec<(u64, u8, usize, usize)> = Vec::new();
        for (i, m) in self.messages.iter().enumerate() {
            ev.extend(m.timestamps.iter().enumerate().map(|(j, &ts)| (ts, 0u8, i, j)));
        }
        ev.extend(self.texts.iter().enumerate().map(|(j, (ts, _))| (*ts, 1u8, 0, j)));
        ev.sort();
        for (ts, class, mi, j) in ev {
            out.extend_from_slice(&HEAD);
            if class == 1 {
                out.push(ID_MSG);
                out.extend_from_slice(&ts.to_le_bytes());
                fixed(&mut out, &self.texts[j].1, 64);
                continue;
            }
            let m = &self.messages[mi];
            out.push(ids[mi]);
            out.extend_from_slice(&ts.to_le_bytes());
            for f in &m.fields {
                let k = kind(f.letter).unwrap_or(Kind::Plain(ScalarType::U8));
                match (&f.data, k) {
                    (WData::Text(v), Kind::Text(n)) => fixed(&mut out, &v[j], n),
                    (WData::Num(Column::F64(v)), Kind::Scaled(t, d)) => {
                        let r = (v[j] * d).round();
                        match t {
                            ScalarType::I16 => out.extend_from_slice(&(r as i16).to_le_bytes()),
                            ScalarType::U16 => out.extend_from_slice(&(r as u16).to_le_bytes()),
                            ScalarType::I32 => out.extend_from_slice(&(r as i32).to_le_bytes()),
                            _ => out.extend_from_slice(&(r as u32).to_le_bytes()),
                        }
                    }
                    (WData::Num(Column::F64(v)), Kind::Half) => out.extend_from_slice(&f64_to_half(v[j]).to_le_bytes()),
                    (WData::Num(Column::I16(v)), Kind::Array16) => {
                        for x in &v[32 * j..32 * j + 32] {
                            out.extend_from_slice(&x.to_le_bytes());
                        }
                    }
                    (WData::Num(c), _) => push_value(&mut out, c, j),
                    _ => {}
                }
            }
        }
        Ok(out)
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
    use super::super::dataflash::{half_to_f32, read_binary};
    use super::super::Selection;
    use super::*;

    #[test]
    fn half_floats_round_trip() {
        for x in [0.0f64, 1.0, -2.5, 65504.0, 1e-5, -3.140625, 0.1, 6.1e-5, 2.0f64.powi(-14)] {
            let h = f64_to_half(x);
            let back = half_to_f32(h) as f64;
            assert!((back - x).abs() <= x.abs() * 4.9e-4 + 3e-8, "{x} -> {back}");
        }
        assert_eq!(f64_to_half(1.0 + 1.0 / 2048.0), 0x3c00, "a tie rounds to even");
        assert_eq!(f64_to_half(1.0 + 3.0 / 2048.0), 0x3c02);
        assert_eq!(half_to_f32(0x3c00), 1.0);
        assert_eq!(half_to_f32(0xc000), -2.0);
        assert_eq!(half_to_f32(0x7bff), 65504.0);
        assert!(half_to_f32(0x7c00).is_infinite());
    }

    #[test]
    fn inconsistent_specs_are_refused() {
        let f = |letter: u8, data: WData| WDfField { name: "X".into(), letter, data, unit: None, multiplier: None };
        let mut s = DataFlashSpec::default();
        s.messages.push(WDfMessage { name: "TOOLONG".into(), timestamps: vec![1], fields: vec![] });
        assert!(matches!(s.to_bytes(), Err(Error::InvalidParameter { .. })));
        s.messages[0].name = "ATT".into();
        s.messages[0].fields.push(f(b'c', WData::Num(Column::F64(vec![400.0]))));
        assert!(matches!(s.to_bytes(), Err(Error::InvalidParameter { .. })), "c holds at most 327.67");
        s.messages[0].fields[0] = f(b'h', WData::Num(Column::F64(vec![1.0])));
        assert!(s.to_bytes().is_err(), "h takes int16 values");
        s.messages[0].fields[0] = f(b'N', WData::Text(vec!["x".repeat(17)]));
        assert!(s.to_bytes().is_err());
        s.messages[0].fields[0] = f(b'f', WData::Num(Column::F32(vec![1.0, 2.0])));
        assert!(matches!(s.to_bytes(), Err(Error::Shape { .. })));
        s.messages[0].fields = (0..16).map(|i| WDfField { name: format!("F{i}"), ..f(b'B', WData::Num(Column::U8(vec![1]))) }).collect();
        assert!(matches!(s.to_bytes(), Err(Error::ResourceLimit { .. })));
        s.messages[0].fields.clear();
        s.messages[0].timestamps = vec![2, 1];
        assert!(s.to_bytes().is_err());
    }

    #[test]
    fn units_and_multipliers_are_declared() {
        let mut s = DataFlashSpec::default();
        s.messages.push(WDfMessage {
            name: "RATE".into(),
            timestamps: vec![10, 20],
            fields: vec![
                WDfField {
                    name: "R".into(),
                    letter: b'f',
                    data: WData::Num(Column::F32(vec![1.0, 2.0])),
                    unit: Some("deg/s".into()),
                    multiplier: Some(1.0),
                },
                WDfField {
                    name: "Alt".into(),
                    letter: b'e',
                    data: WData::Num(Column::F64(vec![1.25, -3.5])),
                    unit: Some("m".into()),
                    multiplier: Some(0.01),
                },
            ],
        });
        let log = read_binary(&s.to_bytes().unwrap(), &Selection::all()).unwrap();
        assert!(log.complete, "{:?}", log.skipped);
        let r: Vec<_> = log.units.iter().filter(|u| u.topic == "RATE").collect();
        assert_eq!(r.len(), 2);
        assert_eq!((r[0].field.as_str(), r[0].unit.as_deref(), r[0].multiplier), ("R", Some("deg/s"), Some(1.0)));
        assert_eq!((r[1].field.as_str(), r[1].unit.as_deref(), r[1].multiplier), ("Alt", Some("m"), Some(0.01)));
        assert_eq!(log.topic("RATE", 0).unwrap().column("Alt"), Some(&Column::F64(vec![1.25, -3.5])));
    }
}
