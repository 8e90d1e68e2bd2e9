//! Batch identification: one ARX structure, or one structure sweep, fitted over many
//! independent record sets in parallel.
//!
//! Owns: the parallel dispatch of [`crate::ident`] estimators over many record sets, the sizing
//! of its worker pool, and the guarantee that a set's result does not depend on how many
//! workers ran or which worker took it. Leaves to others: the estimators themselves
//! ([`crate::ident::arx()`], [`crate::ident::sweep()`]), reading logs ([`crate::logs`]), and
//! everything about files, catalogues and clusters (the Python package's `quadid.batch`).
//!
//! Determinism. The estimators split long sums into fixed blocks and, on a multi-threaded rayon
//! pool, may combine the partial sums in an order that depends on work stealing, so the last bit
//! of a result could depend on scheduling. Here every worker is an OS thread that owns a rayon
//! pool of exactly one thread and runs each of its sets inside it: the partial sums are then
//! always combined in the same order, and set `i`'s result is bit-for-bit the same for any
//! number of workers and any dispatch order. Sets are handed out one at a time from a shared
//! counter (fine-grained, so a slow set does not hold up a worker's queue), and the results
//! are returned in input order.
//!
//! No oversubscription: `workers` OS threads run, each with a one-thread pool, so the batch
//! uses `workers` cores and never more, whatever the size of the global rayon pool.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::error::{Error, Result};
use crate::ident::arx::ArxOptions;
use crate::ident::{self, ArxFit, Criterion, Record, Structure, SweepGrid, SweepOutput};

/// Upper bound on the number of workers of one batch.
pub const MAX_WORKERS: usize = 1024;

/// Upper bound on the number of record sets of one batch call.
pub const MAX_SETS: usize = 10_000_000;

/// The number of workers used for `requested` (0 = every available core), checked against
/// [`MAX_WORKERS`] and never more than the number of sets (an idle thread costs a spawn).
pub fn worker_count(requested: usize, n_sets: usize) -> Result<usize> {
    if requested > MAX_WORKERS {
        return Err(Error::ResourceLimit { what: "batch workers".into(), requested, limit: MAX_WORKERS });
    }
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let w = if requested == 0 { cores } else { requested };
    Ok(w.clamp(1, n_sets.max(1)))
}

/// Runs `job(i)` for `i in 0..n` on `workers` OS threads, each inside its own one-thread rayon
/// pool, and returns the results in index order.
pub fn map_sets<T, F>(n: usize, workers: usize, job: F) -> Result<Vec<T>>
where
    T: Send,
    F: Fn(usize) -> T + Sync,
{
    if n > MAX_SETS {
        return Err(Error::ResourceLimit { what: "batch record sets".into(), requested: n, limit: MAX_SETS });
    }
    let w = worker_count(workers, n)?;
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<T>>> = Mutex::new((0..n).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..w {
            scope.spawn(|| {
                // A worker whose pool cannot be built takes no set; the others take its share.
                let Ok(pool) = rayon::ThreadPoolBuilder::new().num_threads(1).build() else {
                    return;
                };
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    let r = pool.install(|| job(i));
                    if let Ok(mut s) = slots.lock() {
                        s[i] = Some(r);
                    }
                }
            });
        }
    });
    // A job that panicked has already ended the scope with its panic; a slot left empty here
    // means no worker thread could be started.
    let slots = slots.into_inner().unwrap_or_default();
    let mut out = Vec::with_capacity(n);
    for s in slots {
        match s {
            Some(r) => out.push(r),
            None => {
                return Err(Error::ResourceLimit { what: "batch worker threads the system would start".into(), requested: w, limit: 0 })
            }
        }
    }
    if out.len() != n {
        return Err(Error::ResourceLimit { what: "batch worker threads the system would start".into(), requested: w, limit: 0 });
    }
    Ok(out)
}

/// BLAKE3 digest (32 bytes) of a file's bytes: the content hash by which a batch catalogue
/// identifies a log. BLAKE3 rather than a slower SHA-2/BLAKE2: it is a cryptographic hash
/// (renaming or copying a log never makes it a new log, and no edit makes two logs collide),
/// and its tree mode hashes 16 independent 1 KiB chunks at once with SIMD (about 3 GB/s on one
/// core here), so hashing a log costs a small fraction of decoding it. Read in 64 KiB blocks
/// through one reused buffer: memory stays bounded for any size, the block is still in the L2
/// cache when it is hashed, and no fresh pages are faulted in (a buffer the size of the file,
/// or a memory map, measured slower for logs of a few MB for that reason).
pub fn hash_file(path: &std::path::Path) -> std::io::Result<[u8; 32]> {
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
    let mut h = blake3::Hasher::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = match f.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        h.update(&buf[..n]);
    }
    Ok(*h.finalize().as_bytes())
}

/// JSON text of a row-major float64 array of `shape` (nested lists, one level per axis; a 0-d
/// array is one number), non-finite values written as `null`. The catalogue stores parameter
/// vectors, covariance matrices and poles as JSON; Python's shortest-repr float formatting costs
/// about 1.5 us a value, which made a covariance's text most of the cost of recording a log.
/// Each value is written as the shortest decimal that reads back to the same double
/// (`{:e}`: `1.25e-3`), which is what Python's `repr` guarantees too, so `json.loads` of
/// either text gives identical floats.
pub fn json_array(data: &[f64], shape: &[usize]) -> Result<String> {
    let n: usize = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).unwrap_or(usize::MAX);
    if n != data.len() {
        return Err(Error::shape("array data for its shape", n, data.len()));
    }
    fn write(out: &mut String, data: &[f64], shape: &[usize]) {
        use std::fmt::Write;
        match shape.split_first() {
            None => {
                let v = data[0];
                if v.is_finite() {
                    let _ = write!(out, "{v:e}");
                } else {
                    out.push_str("null");
                }
            }
            Some((&d, rest)) => {
                let stride: usize = rest.iter().product();
                out.push('[');
                for i in 0..d {
                    if i > 0 {
                        out.push_str(", ");
                    }
                    write(out, &data[i * stride..(i + 1) * stride], rest);
                }
                out.push(']');
            }
        }
    }
    let mut out = String::with_capacity(24 * data.len() + 2);
    write(&mut out, data, shape);
    Ok(out)
}

/// Fits the ARX structure `s` to every record set of `sets` (each set is one or more records of
/// one log, see [`ident::Record`]); `workers` as [`worker_count`]. Set `i`'s entry is exactly
/// what [`ident::arx()`] returns for it (after [`ident::check_range`], which the single-fit
/// path leaves to the caller), so one bad set costs only its own entry.
pub fn arx_many(sets: &[Vec<Record<'_>>], s: &Structure, opts: &ArxOptions, workers: usize) -> Result<Vec<Result<ArxFit>>> {
    map_sets(sets.len(), workers, |i| {
        ident::check_range(&sets[i])?;
        ident::arx(&sets[i], s, opts)
    })
}

/// Runs the structure sweep of `grid` on every record set (`vals[i]`, when given, is set `i`'s
/// validation data); each entry is exactly what [`ident::sweep()`] returns for that set.
pub fn sweep_many(
    sets: &[Vec<Record<'_>>],
    vals: Option<&[Vec<Record<'_>>]>,
    grid: &SweepGrid,
    criterion: Criterion,
    require_stable: bool,
    workers: usize,
) -> Result<Vec<Result<SweepOutput>>> {
    if let Some(v) = vals {
        if v.len() != sets.len() {
            return Err(Error::shape("validation sets", sets.len(), v.len()));
        }
    }
    map_sets(sets.len(), workers, |i| {
        let v = vals.map(|v| v[i].as_slice());
        ident::check_range(&sets[i])?;
        if let Some(v) = v {
            ident::check_range(v)?;
        }
        ident::sweep(&sets[i], grid, v, criterion, require_stable)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fourth-order system `A(q) y = B(q) u + e` with poles `r e^{+-j w}`, driven by a
    /// pseudo-random binary input; deterministic from `seed`.
    fn record(n: usize, seed: u64, scale: f64) -> (Vec<f64>, Vec<f64>) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (r1, w1, r2, w2) = (0.9 * scale, 0.3, 0.7 * scale, 1.1);
        // (1 - 2 r cos w q^-1 + r^2 q^-2) for each pair, multiplied out.
        let p1 = [1.0, -2.0 * r1 * f64::cos(w1), r1 * r1];
        let p2 = [1.0, -2.0 * r2 * f64::cos(w2), r2 * r2];
        let mut a = [0.0; 5];
        for i in 0..3 {
            for j in 0..3 {
                a[i + j] += p1[i] * p2[j];
            }
        }
        let b = [0.0, 0.5, 0.3, -0.1, 0.05];
        let u: Vec<f64> = (0..n).map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 }).collect();
        let mut y = vec![0.0; n];
        for t in 0..n {
            let mut v = 0.01 * (rng.random::<f64>() - 0.5);
            for k in 1..5 {
                if t >= k {
                    v += b[k] * u[t - k] - a[k] * y[t - k];
                }
            }
            y[t] = v;
        }
        (y, u)
    }

    #[test]
    fn results_do_not_depend_on_worker_count_and_equal_one_by_one_fits() {
        let data: Vec<(Vec<f64>, Vec<f64>)> = (0..9).map(|i| record(3000, i, 1.0 - 0.01 * i as f64)).collect();
        let sets: Vec<Vec<Record<'_>>> = data.iter().map(|(y, u)| vec![Record::new(y, vec![u.as_slice()])]).collect();
        let s = Structure::siso(4, 4, 1);
        let opts = ArxOptions::default();
        let one = arx_many(&sets, &s, &opts, 1).unwrap();
        let three = arx_many(&sets, &s, &opts, 3).unwrap();
        for (i, (a, b)) in one.iter().zip(&three).enumerate() {
            let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
            assert_eq!(a.params, b.params, "set {i}");
            let direct = ident::arx(&sets[i], &s, &opts).unwrap();
            assert_eq!(a.params, direct.params, "set {i} one by one");
        }
        // The true A is recovered (noise is small): a1 = -2 r1 cos w1 - 2 r2 cos w2.
        let (r1, r2) = (0.9, 0.7);
        let a1 = -2.0 * r1 * f64::cos(0.3) - 2.0 * r2 * f64::cos(1.1);
        let p = &one[0].as_ref().unwrap().params;
        assert!((p[0] - a1).abs() < 1e-2, "a1 {} vs {a1}", p[0]);
    }

    #[test]
    fn a_bad_set_costs_only_its_entry() {
        let (y, u) = record(500, 1, 1.0);
        let short = [1.0, 2.0];
        let zeros = vec![0.0; 500];
        let sets = vec![
            vec![Record::new(&y, vec![u.as_slice()])],
            vec![Record::new(&short, vec![&short[..]])],
            vec![Record::new(&y, vec![zeros.as_slice()])],
            vec![Record::new(&y, vec![u.as_slice()])],
        ];
        let out = arx_many(&sets, &Structure::siso(4, 4, 1), &ArxOptions::default(), 2).unwrap();
        assert!(out[0].is_ok() && out[3].is_ok());
        assert!(matches!(out[1], Err(Error::TooShort { .. })));
        assert!(matches!(out[2], Err(Error::NotExcited { .. })));
        assert_eq!(out[0].as_ref().unwrap().params, out[3].as_ref().unwrap().params);
    }

    #[test]
    fn sweep_many_equals_sweep() {
        let data: Vec<(Vec<f64>, Vec<f64>)> = (0..4).map(|i| record(2000, 10 + i, 1.0)).collect();
        let sets: Vec<Vec<Record<'_>>> = data.iter().map(|(y, u)| vec![Record::new(y, vec![u.as_slice()])]).collect();
        let grid = SweepGrid { na: vec![1, 2, 3, 4, 5], nb: vec![1, 2, 3, 4], nk: vec![1, 2] };
        let many = sweep_many(&sets, None, &grid, Criterion::Aic, true, 2).unwrap();
        for (i, m) in many.iter().enumerate() {
            let m = m.as_ref().unwrap();
            let d = ident::sweep(&sets[i], &grid, None, Criterion::Aic, true).unwrap();
            assert_eq!(m.best, d.best);
            let (rm, rd) = (&m.rows[m.best], &d.rows[d.best]);
            assert_eq!((rm.na, rm.nb, rm.nk), (rd.na, rd.nb, rd.nk));
            assert_eq!(rm.params, rd.params);
        }
        // The true structure (4, 4, 1) or a neighbour is chosen.
        let m = many[0].as_ref().unwrap();
        assert!(m.rows[m.best].na >= 4);
    }

    #[test]
    fn out_of_range_and_non_finite_sets_cost_only_their_entry() {
        let (y, u) = record(500, 2, 1.0);
        let mut big = y.clone();
        big[17] = 3e150;
        let mut nan = u.clone();
        nan[40] = f64::NAN;
        let sets = vec![
            vec![Record::new(&big, vec![u.as_slice()])],
            vec![Record::new(&y, vec![nan.as_slice()])],
            vec![Record::new(&y, vec![u.as_slice()])],
        ];
        let out = arx_many(&sets, &Structure::siso(2, 2, 1), &ArxOptions::default(), 2).unwrap();
        match &out[0] {
            Err(Error::OutOfRange { what, value, limit }) => {
                assert_eq!(what, "y");
                assert_eq!((*value, *limit), (3e150, 1e150));
            }
            other => panic!("expected OutOfRange, got {other:?}"),
        }
        assert!(matches!(&out[1], Err(Error::NonFinite { index: 40, count: 1, .. })));
        assert!(out[2].is_ok());
        let grid = SweepGrid { na: vec![1, 2], nb: vec![1], nk: vec![1] };
        let sw = sweep_many(&sets, None, &grid, Criterion::Aic, true, 1).unwrap();
        assert!(matches!(&sw[0], Err(Error::OutOfRange { .. })) && sw[2].is_ok());
    }

    #[test]
    fn hash_file_is_blake3_of_the_bytes() {
        // BLAKE3 of the empty input, from the BLAKE3 specification's test vectors.
        let dir = std::env::temp_dir().join(format!("quadcore-hash-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let empty = dir.join("empty");
        std::fs::write(&empty, b"").unwrap();
        let hex = |d: [u8; 32]| d.iter().map(|b| format!("{b:02x}")).collect::<String>();
        assert_eq!(hex(hash_file(&empty).unwrap()), "af1349b9f5f9a1a6a0404dea36dcc9499bcb25c9adc112b7cc9a93cae41f3262");
        // A file longer than the read block hashes as its bytes in one piece.
        let big: Vec<u8> = (0..(3 << 20) + 12345).map(|i| (i * 7 % 251) as u8).collect();
        let p = dir.join("big");
        std::fs::write(&p, &big).unwrap();
        assert_eq!(hash_file(&p).unwrap(), *blake3::hash(&big).as_bytes());
        assert!(hash_file(&dir.join("missing")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn json_array_round_trips_every_double() {
        assert_eq!(json_array(&[1.0, -0.5, f64::NAN, 1e-300, f64::INFINITY], &[5]).unwrap(), "[1e0, -5e-1, null, 1e-300, null]");
        assert_eq!(json_array(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &[2, 3]).unwrap(), "[[1e0, 2e0, 3e0], [4e0, 5e0, 6e0]]");
        assert_eq!(json_array(&[2.5], &[]).unwrap(), "2.5e0");
        assert_eq!(json_array(&[], &[0]).unwrap(), "[]");
        assert_eq!(json_array(&[], &[2, 0]).unwrap(), "[[], []]");
        assert!(json_array(&[1.0], &[2]).is_err());
        // Shortest text that reads back to the same bits, for awkward doubles.
        for v in [0.1, 1.0 / 3.0, f64::MAX, f64::MIN_POSITIVE, 5e-324, -123456.789e-20, 2f64.powi(60)] {
            let t = json_array(&[v], &[]).unwrap();
            assert_eq!(t.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{t}");
        }
    }

    #[test]
    fn limits_are_checked_before_anything_runs() {
        assert!(matches!(worker_count(MAX_WORKERS + 1, 3), Err(Error::ResourceLimit { .. })));
        assert_eq!(worker_count(8, 3).unwrap(), 3);
        assert_eq!(worker_count(0, 0).unwrap(), 1);
        let empty: Vec<Vec<Record<'_>>> = Vec::new();
        assert!(arx_many(&empty, &Structure::siso(1, 1, 1), &ArxOptions::default(), 2).unwrap().is_empty());
    }
}
