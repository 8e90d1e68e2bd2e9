//! Bindings of `quadcore::logs`: decode the bytes of a log (a read-only memory map of the file
//! made by the Python layer, or `bytes`) into plain dicts of numpy columns, write a ULog from
//! typed columns. The bytes are decoded in place, detached; each decoded column moves into its
//! numpy array without a copy.

use std::collections::HashMap;
use std::io::Write;

use numpy::{IntoPyArray, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList, PyTuple};
use quadcore::logs::ulog_writer::{UlogSpec, WField, WTopic};
use quadcore::logs::{self, Column, Dropout, Log, LoggedMessage, ScalarType, Selection, Value};
use quadcore::Error;

use crate::errors::{guarded, guarded_attached, to_pyerr};

/// Largest log file read (bytes): 8 GiB, far above any flight log, below what would exhaust memory.
const MAX_LOG_BYTES: u64 = 8 << 30;

fn value<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Int(i) => i.into_pyobject(py)?.into_any(),
        Value::UInt(u) => u.into_pyobject(py)?.into_any(),
        Value::Float(f) => f.into_pyobject(py)?.into_any(),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Str(s) => s.into_pyobject(py)?.into_any(),
        Value::Bytes(b) => PyBytes::new(py, b).into_any(),
    })
}

/// Largest column (bytes) merged into a run. Merging saves a numpy array per column (about a
/// microsecond), copying a long column costs more than that: with this bound, reading every
/// topic of the shared ULogs took 3.5 %-7.6 % less time than merging every column.
const RUN_COLUMN_MAX_BYTES: usize = 4096;

/// Appends the columns of one topic as runs: consecutive columns of the same type and length
/// (all of a topic's columns have one length, its record count), each of at most
/// [`RUN_COLUMN_MAX_BYTES`], are copied into one `(k, n)` array, so that the k columns become
/// rows of a single numpy array; a run of one column is handed over as that column's 1-D array,
/// without a copy. Python takes each column as a row view of its run: one numpy allocation per
/// run instead of one per field (a PX4 topic such as `actuator_outputs` has 40 fields of one
/// type in a row).
fn push_runs<'py>(
    py: Python<'py>,
    cols: Vec<(String, Column)>,
    names: &Bound<'py, PyList>,
    runs: &Bound<'py, PyList>,
    with_names: bool,
) -> PyResult<()> {
    // Run boundaries first, so that each run's buffer is allocated once at its final size.
    let same = |a: &Column, b: &Column| {
        std::mem::discriminant(a) == std::mem::discriminant(b)
            && a.len() == b.len()
            && a.len() * a.scalar_type().size() <= RUN_COLUMN_MAX_BYTES
    };
    let mut bounds = Vec::new();
    let mut i = 0;
    while i < cols.len() {
        let mut j = i + 1;
        while j < cols.len() && same(&cols[i].1, &cols[j].1) {
            j += 1;
        }
        bounds.push(j - i);
        i = j;
    }
    macro_rules! run {
        ($var:ident, $v:ident, $it:ident, $k:ident) => {{
            if $k == 1 {
                $v.into_pyarray(py).into_any()
            } else {
                let n = $v.len();
                let mut buf = Vec::with_capacity($k * n);
                buf.extend_from_slice(&$v);
                drop($v);
                for _ in 1..$k {
                    if let Some((nm, Column::$var(w))) = $it.next() {
                        if with_names {
                            names.append(nm)?;
                        }
                        buf.extend_from_slice(&w);
                    }
                }
                // One owning (k, n) array (no reshaped view): its rows then cannot be made
                // writeable again once it is read-only.
                let a = numpy::ndarray::Array2::from_shape_vec(($k, n), buf)
                    .map_err(|e| to_pyerr(py, &Error::invalid("columns", e.to_string(), "columns of one length")))?;
                a.into_pyarray(py).into_any()
            }
        }};
    }
    let mut it = cols.into_iter();
    for k in bounds {
        let Some((name, first)) = it.next() else { break };
        if with_names {
            names.append(name)?;
        }
        let arr = match first {
            Column::I8(v) => run!(I8, v, it, k),
            Column::U8(v) => run!(U8, v, it, k),
            Column::I16(v) => run!(I16, v, it, k),
            Column::U16(v) => run!(U16, v, it, k),
            Column::I32(v) => run!(I32, v, it, k),
            Column::U32(v) => run!(U32, v, it, k),
            Column::I64(v) => run!(I64, v, it, k),
            Column::U64(v) => run!(U64, v, it, k),
            Column::F32(v) => run!(F32, v, it, k),
            Column::F64(v) => run!(F64, v, it, k),
        };
        runs.append(arr)?;
    }
    Ok(())
}

/// Fills `td` (the dict of a `TopicData` being built) with the columns of one topic, from the
/// `names` and `runs` of [`push_runs`], in record order: each run is made read-only, each of
/// its rows becomes a column (a view, no copy, read-only like its run), a one-column run is the
/// column itself. `t`, the record times in seconds (timestamp [us] * 1e-6, float64), comes
/// right after `timestamp` (first when the topic has none, empty when it has no timestamp),
/// unless the record has a field named `t`. Done here rather than in Python: a log has
/// thousands of columns, and each view costs a fraction of what a Python loop spends on it.
#[pyfunction]
fn logs_fill_columns<'py>(py: Python<'py>, td: &Bound<'py, PyDict>, names: &Bound<'py, PyList>, runs: &Bound<'py, PyList>) -> PyResult<()> {
    let kw = PyDict::new(py);
    kw.set_item("write", false)?;
    let mut cols: Vec<(Bound<'py, PyAny>, Bound<'py, PyAny>)> = Vec::with_capacity(names.len());
    let mut j = 0usize;
    for r in runs.iter() {
        r.call_method("setflags", (), Some(&kw))?;
        let k = if r.cast::<numpy::PyUntypedArray>()?.ndim() == 1 { 0 } else { r.len()? };
        if k == 0 {
            cols.push((names.get_item(j)?, r));
            j += 1;
        } else {
            for i in 0..k {
                cols.push((names.get_item(j)?, r.get_item(i)?));
                j += 1;
            }
        }
    }
    let is = |c: &(Bound<'py, PyAny>, Bound<'py, PyAny>), s: &str| c.0.eq(s).unwrap_or(false);
    if cols.iter().any(|c| is(c, "t")) {
        for (n, a) in cols {
            td.set_item(n, a)?;
        }
        return Ok(());
    }
    let t = match cols.iter().find(|c| is(c, "timestamp")) {
        None => Vec::<f64>::new().into_pyarray(py).into_any(),
        Some((_, ts)) => match ts.cast::<numpy::PyArray1<u64>>() {
            // (us as f64) * 1e-6, as numpy's astype(float64) * 1e-6 rounds it.
            Ok(a) => a.readonly().as_array().iter().map(|&v| v as f64 * 1e-6).collect::<Vec<f64>>().into_pyarray(py).into_any(),
            Err(_) => ts.call_method1("astype", ("float64",))?.call_method1("__mul__", (1e-6,))?,
        },
    };
    t.call_method("setflags", (), Some(&kw))?;
    let after_first = cols.first().is_some_and(|c| is(c, "timestamp"));
    let mut rest = cols.into_iter();
    if after_first {
        if let Some((n, a)) = rest.next() {
            td.set_item(n, a)?;
        }
    }
    td.set_item("t", t)?;
    for (n, a) in rest {
        td.set_item(n, a)?;
    }
    Ok(())
}

fn type_str(t: ScalarType) -> &'static str {
    logs::ulog::type_name(t)
}

fn to_dict<'py>(py: Python<'py>, log: Log) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("format", log.format.map(|f| f.key()))?;
    d.set_item("format_name", log.format.map(|f| f.name()))?;
    d.set_item("version", log.version)?;
    d.set_item("start_timestamp", log.start_timestamp)?;
    d.set_item("last_timestamp", log.last_timestamp)?;
    d.set_item("complete", log.complete)?;
    d.set_item("n_sync", log.n_sync)?;
    d.set_item("n_bytes", log.n_bytes)?;
    let sk = PyList::empty(py);
    for s in &log.skipped {
        sk.append((s.start, s.end, s.reason.as_str()))?;
    }
    d.set_item("skipped", sk)?;
    let dr = PyList::empty(py);
    for x in &log.dropouts {
        dr.append((x.timestamp, x.duration_ms))?;
    }
    d.set_item("dropouts", dr)?;
    let ms = PyList::empty(py);
    for m in &log.messages {
        ms.append((m.timestamp, m.level, m.tag, m.text.as_str()))?;
    }
    d.set_item("messages", ms)?;
    // A dict of the initial values; the first definition of a name wins, as in pyulog.
    let pl = PyDict::new(py);
    for (k, v) in &log.parameters {
        if !pl.contains(k.as_str())? {
            pl.set_item(k.as_str(), value(py, v)?)?;
        }
    }
    d.set_item("parameters", pl)?;
    let dl = PyList::empty(py);
    for (b, k, v) in &log.default_parameters {
        dl.append((*b, k.as_str(), value(py, v)?))?;
    }
    d.set_item("default_parameters", dl)?;
    let cl = PyList::empty(py);
    for c in &log.changed_parameters {
        cl.append((c.timestamp, c.name.as_str(), value(py, &c.value)?))?;
    }
    d.set_item("changed_parameters", cl)?;
    let il = PyList::empty(py);
    for (k, v) in &log.info {
        il.append((k.as_str(), value(py, v)?))?;
    }
    d.set_item("info", il)?;
    let iml = PyList::empty(py);
    for (k, lists) in &log.info_multiple {
        let outer = PyList::empty(py);
        for l in lists {
            let inner = PyList::empty(py);
            for v in l {
                inner.append(value(py, v)?)?;
            }
            outer.append(inner)?;
        }
        iml.append((k.as_str(), outer))?;
    }
    d.set_item("info_multiple", iml)?;
    let tl = PyList::empty(py);
    // One Python string per scalar type, shared by every field of that type: a log has
    // thousands of fields and a dozen types.
    let mut type_strs: HashMap<&'static str, Bound<'py, pyo3::types::PyString>> = HashMap::new();
    for t in log.topics {
        let td = PyDict::new(py);
        td.set_item("name", t.name.as_str())?;
        td.set_item("instance", t.instance)?;
        td.set_item("n_records", t.n_records)?;
        td.set_item("decoded", t.decoded)?;
        // (first, last, count) of the decoded timestamps [us], so a summary of every topic
        // (its rate) needs no column in Python.
        let span = t.columns.iter().find(|(n, _)| n == "timestamp").and_then(|(_, c)| match c {
            Column::U64(v) if !v.is_empty() => Some((v[0], v[v.len() - 1], v.len())),
            _ => None,
        });
        td.set_item("ts_span", span)?;
        // Names and types as two lists of strings rather than one tuple per field: a log has
        // thousands of fields, and strings are not tracked by Python's cycle collector.
        let (fnames, ftypes) = (PyList::empty(py), PyList::empty(py));
        for f in &t.fields {
            fnames.append(f.name.as_str())?;
            let ty = type_str(f.ty);
            let s = type_strs.entry(ty).or_insert_with(|| pyo3::types::PyString::new(py, ty));
            ftypes.append(s.clone())?;
        }
        // Every field decoded in record order (the common case, no field selection): the
        // column names are the field names, and the same list is handed over once.
        let all_decoded = t.columns.len() == t.fields.len() && t.columns.iter().zip(&t.fields).all(|((n, _), f)| *n == f.name);
        let (names, runs) = (PyList::empty(py), PyList::empty(py));
        push_runs(py, t.columns, &names, &runs, !all_decoded)?;
        td.set_item("names", if all_decoded { &fnames } else { &names })?;
        td.set_item("field_names", fnames)?;
        td.set_item("field_types", ftypes)?;
        td.set_item("runs", runs)?;
        tl.append(td)?;
    }
    d.set_item("topics", tl)?;
    let tcl = PyList::empty(py);
    for c in log.text_columns {
        tcl.append((c.topic, c.instance, c.field, c.values))?;
    }
    d.set_item("text_columns", tcl)?;
    let ul = PyList::empty(py);
    for u in log.units {
        ul.append((u.topic, u.field, u.unit, u.multiplier))?;
    }
    d.set_item("units", ul)?;
    Ok(d)
}

fn selection(topics: Option<Vec<String>>, fields: Option<HashMap<String, Vec<String>>>) -> Selection {
    Selection { topics, fields: fields.unwrap_or_default() }
}

/// Runs `f` on the bytes of a log handed over by Python: `bytes`, or a 1-D contiguous uint8
/// array (the Python layer passes a read-only memory map of the file, so the file is never
/// copied). Immutable bytes and read-only arrays are decoded with the GIL released; a writable
/// array keeps the GIL, so that no Python thread can change it while Rust reads it.
fn with_log_bytes<T: Send>(py: Python<'_>, data: &Bound<'_, PyAny>, f: impl FnOnce(&[u8]) -> quadcore::Result<T> + Send) -> PyResult<T> {
    let limit = |n: usize| -> PyResult<()> {
        if n as u64 > MAX_LOG_BYTES {
            let e = Error::ResourceLimit { what: "log data".into(), requested: n, limit: MAX_LOG_BYTES as usize };
            return Err(to_pyerr(py, &e));
        }
        Ok(())
    };
    if let Ok(b) = data.cast::<PyBytes>() {
        let bytes = b.as_bytes();
        limit(bytes.len())?;
        return guarded(py, || f(bytes));
    }
    let refuse = || {
        let found = data.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
        to_pyerr(py, &Error::invalid("data", found, "bytes or a 1-D contiguous uint8 array"))
    };
    let arr = data.extract::<PyReadonlyArray1<'_, u8>>().map_err(|_| refuse())?;
    let bytes = arr.as_slice().map_err(|_| refuse())?;
    limit(bytes.len())?;
    if data.getattr("flags")?.getattr("writeable")?.extract::<bool>()? {
        guarded_attached(py, || f(bytes))
    } else {
        guarded(py, || f(bytes))
    }
}

/// The format key recognised from the first bytes of a file, or None.
#[pyfunction]
fn logs_detect(data: &[u8]) -> Option<&'static str> {
    logs::detect(data).map(|f| f.key())
}

fn py_value(v: &Bound<'_, PyAny>, what: &str) -> quadcore::Result<Value> {
    if let Ok(b) = v.cast::<pyo3::types::PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if let Ok(i) = v.extract::<i64>() {
        if v.is_instance_of::<pyo3::types::PyInt>() {
            return Ok(Value::Int(i));
        }
    }
    if v.is_instance_of::<pyo3::types::PyInt>() {
        if let Ok(u) = v.extract::<u64>() {
            return Ok(Value::UInt(u));
        }
        return Err(Error::invalid(what, "an integer", "an integer in the int64 or uint64 range"));
    }
    if let Ok(f) = v.extract::<f64>() {
        if !f.is_finite() {
            return Err(Error::invalid(what, f, "a finite number"));
        }
        return Ok(Value::Float(f));
    }
    if let Ok(s) = v.extract::<String>() {
        return Ok(Value::Str(s));
    }
    if let Ok(b) = v.cast::<PyBytes>() {
        return Ok(Value::Bytes(b.as_bytes().to_vec()));
    }
    Err(Error::invalid(what, v.get_type().name().map(|n| n.to_string()).unwrap_or_default(), "an int, float, bool, str or bytes"))
}

fn field_column(a: &Bound<'_, PyAny>, ty: &str, what: &str) -> quadcore::Result<(Column, ScalarType)> {
    macro_rules! take {
        ($t:ty, $var:ident, $st:expr) => {{
            let arr = a.cast::<numpy::PyArrayDyn<$t>>().map_err(|_| Error::invalid(what, ty, "a numpy array of the named dtype"))?;
            let ro = arr.try_readonly().map_err(|_| Error::invalid(what, ty, "an array not being written elsewhere"))?;
            let v: Vec<$t> = ro.as_array().iter().copied().collect();
            (Column::$var(v), $st)
        }};
    }
    Ok(match ty {
        "int8" => take!(i8, I8, ScalarType::I8),
        "bool" => take!(i8, I8, ScalarType::Bool),
        "uint8" => take!(u8, U8, ScalarType::U8),
        "int16" => take!(i16, I16, ScalarType::I16),
        "uint16" => take!(u16, U16, ScalarType::U16),
        "int32" => take!(i32, I32, ScalarType::I32),
        "uint32" => take!(u32, U32, ScalarType::U32),
        "int64" => take!(i64, I64, ScalarType::I64),
        "uint64" => take!(u64, U64, ScalarType::U64),
        "float32" => take!(f32, F32, ScalarType::F32),
        "float64" => take!(f64, F64, ScalarType::F64),
        other => {
            return Err(Error::invalid(
                what,
                other,
                "one of int8, uint8, int16, uint16, int32, uint32, int64, uint64, float32, float64, bool",
            ))
        }
    })
}

/// One field of a topic to write: (name, array length or 0, values, numpy dtype name).
type FieldSpec<'py> = (String, usize, Bound<'py, PyAny>, String);
/// One topic to write: (name, instance, timestamps, fields).
type TopicSpec<'py> = (String, u32, numpy::PyReadonlyArray1<'py, u64>, Vec<FieldSpec<'py>>);

/// Writes a ULog file atomically (temporary file in the same folder, then a rename).
///
/// `topics`: list of `(name, instance, timestamps u64 array, [(field, len, array, dtype name)])`,
/// `parameters` / `info`: lists of `(name, value)`, `messages`: `(timestamp, level byte, tag or
/// None, text)`, `dropouts`: `(timestamp, duration_ms)`. Returns the number of bytes written.
#[pyfunction]
#[pyo3(signature = (path, start_timestamp, topics, parameters, info, messages, dropouts, sync_every))]
#[allow(clippy::too_many_arguments)]
fn logs_write_ulog(
    py: Python<'_>,
    path: &str,
    start_timestamp: u64,
    topics: &Bound<'_, PyList>,
    parameters: Vec<(String, Bound<'_, PyAny>)>,
    info: Vec<(String, Bound<'_, PyAny>)>,
    messages: Vec<(u64, u8, Option<u16>, String)>,
    dropouts: Vec<(u64, u16)>,
    sync_every: usize,
) -> PyResult<usize> {
    let err = |e: Error| to_pyerr(py, &e);
    let mut spec = UlogSpec::new(start_timestamp);
    spec.sync_every = sync_every;
    for t in topics.iter() {
        let t = t.cast::<PyTuple>().map_err(|_| err(Error::invalid("topics", "an entry", "a tuple")))?;
        let (name, instance, ts, fields): TopicSpec<'_> = t.extract()?;
        let timestamps: Vec<u64> = ts.as_array().iter().copied().collect();
        let mut wf = Vec::with_capacity(fields.len());
        for (fname, len, arr, dt) in fields {
            let what = format!("{name}.{fname}");
            let (col, st) = field_column(&arr, &dt, &what).map_err(err)?;
            wf.push(WField { name: fname, len, data: col, ty: st });
        }
        spec.topics.push(WTopic { name, instance, timestamps, fields: wf });
    }
    for (k, v) in parameters {
        let val = py_value(&v, &format!("parameters[{k:?}]")).map_err(err)?;
        spec.parameters.push((k, val));
    }
    for (k, v) in info {
        let val = py_value(&v, &format!("info[{k:?}]")).map_err(err)?;
        spec.info.push((k, val));
    }
    for (ts, level, tag, text) in messages {
        spec.messages.push(LoggedMessage { timestamp: ts, level, tag, text });
    }
    for (ts, d) in dropouts {
        spec.dropouts.push(Dropout { timestamp: ts, duration_ms: d });
    }
    let p = path.to_string();
    guarded(py, move || {
        let bytes = spec.to_bytes()?;
        write_atomic(&p, &bytes)?;
        Ok(bytes.len())
    })
}

fn write_atomic(path: &str, bytes: &[u8]) -> quadcore::Result<()> {
    let target = std::path::Path::new(path);
    let io = |e: std::io::Error| Error::invalid("path", path, &format!("a writable file path ({e})"));
    let dir = target.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    let name = target.file_name().ok_or_else(|| Error::invalid("path", path, "a file path"))?;
    let tmp = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    let res = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, target)
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    Ok(())
}

// -- Betaflight: several logs per file --

/// Most logs addressable by index (far above the logs an SD card or flash chip holds).
const MAX_LOG_INDEX: usize = 1_000_000;

fn check_index(index: usize) -> quadcore::Result<()> {
    if index > MAX_LOG_INDEX {
        return Err(Error::invalid("index", index, &format!("a log index in 0..={MAX_LOG_INDEX}")));
    }
    Ok(())
}

/// Decodes log `index` (0-based) of the log bytes `data` (see [`with_log_bytes`]).
#[pyfunction]
#[pyo3(signature = (data, index, topics=None, fields=None))]
fn logs_read_log<'py>(
    py: Python<'py>,
    data: &Bound<'py, PyAny>,
    index: usize,
    topics: Option<Vec<String>>,
    fields: Option<HashMap<String, Vec<String>>>,
) -> PyResult<Bound<'py, PyDict>> {
    let sel = selection(topics, fields);
    let log = with_log_bytes(py, data, |b| {
        check_index(index)?;
        logs::read_log(b, &sel, index)
    })?;
    to_dict(py, log)
}

/// Number of logs in the log bytes `data` (1 for formats with one log per file).
#[pyfunction]
fn logs_log_count(py: Python<'_>, data: &Bound<'_, PyAny>) -> PyResult<usize> {
    with_log_bytes(py, data, logs::log_count)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(logs_read_log, m)?)?;
    m.add_function(wrap_pyfunction!(logs_log_count, m)?)?;
    m.add_function(wrap_pyfunction!(logs_detect, m)?)?;
    m.add_function(wrap_pyfunction!(logs_fill_columns, m)?)?;
    m.add_function(wrap_pyfunction!(logs_write_ulog, m)?)?;
    m.add_function(wrap_pyfunction!(logs_write_dataflash, m)?)?;
    Ok(())
}

// -- ArduPilot DataFlash writer -----------------------------------------------------------

/// One field of a DataFlash message to write: (label, type letter, values: a numpy array or a
/// list of str, numpy dtype name or "str", unit or None, multiplier or None).
type DfFieldSpec<'py> = (String, String, Bound<'py, PyAny>, String, Option<String>, Option<f64>);
/// One DataFlash message to write: (name, TimeUS timestamps, fields).
type DfMessageSpec<'py> = (String, numpy::PyReadonlyArray1<'py, u64>, Vec<DfFieldSpec<'py>>);

/// Writes a DataFlash `.bin` file atomically (temporary file in the same folder, then a rename).
///
/// `messages`: list of `(name, timestamps u64 array, [(label, letter, values, dtype name or
/// "str", unit, multiplier)])`; `parameters`: `(name, value)`; `texts`: `(timestamp, text)`.
/// Returns the number of bytes written.
#[pyfunction]
#[pyo3(signature = (path, start_timestamp, messages, parameters, texts))]
fn logs_write_dataflash(
    py: Python<'_>,
    path: &str,
    start_timestamp: u64,
    messages: &Bound<'_, PyList>,
    parameters: Vec<(String, f64)>,
    texts: Vec<(u64, String)>,
) -> PyResult<usize> {
    use quadcore::logs::dataflash_writer::{DataFlashSpec, WData, WDfField, WDfMessage};
    let err = |e: Error| to_pyerr(py, &e);
    let mut spec = DataFlashSpec { start_timestamp, parameters, texts, ..DataFlashSpec::default() };
    for m in messages.iter() {
        let m = m.cast::<PyTuple>().map_err(|_| err(Error::invalid("messages", "an entry", "a tuple")))?;
        let (name, ts, fields): DfMessageSpec<'_> = m.extract()?;
        let timestamps: Vec<u64> = ts.as_array().iter().copied().collect();
        let mut wf = Vec::with_capacity(fields.len());
        for (label, letter, values, dt, unit, multiplier) in fields {
            let what = format!("{name}.{label}");
            let &[l] = letter.as_bytes() else {
                return Err(err(Error::invalid("letter", &what, "one DataFlash type letter")));
            };
            let data = if dt == "str" {
                WData::Text(values.extract::<Vec<String>>().map_err(|_| err(Error::invalid(&what, "values", "a list of str")))?)
            } else {
                WData::Num(field_column(&values, &dt, &what).map_err(err)?.0)
            };
            wf.push(WDfField { name: label, letter: l, data, unit, multiplier });
        }
        spec.messages.push(WDfMessage { name, timestamps, fields: wf });
    }
    let p = path.to_string();
    guarded(py, move || {
        let bytes = spec.to_bytes()?;
        write_atomic(&p, &bytes)?;
        Ok(bytes.len())
    })
}
