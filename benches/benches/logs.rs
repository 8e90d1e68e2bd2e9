//! Throughput of the flight-log readers in MB/s: every shared PX4 ULog read in full, a
//! selection of 3 topics, and a synthetic 20 MB ULog written by the writer (always available);
//! every log of every shared Betaflight blackbox file; ArduPilot DataFlash: a synthetic `.bin`
//! from the writer (all messages, one message) and the shared text logs.
//!
//! The shared logs are looked up in `$QUADID_SHARED_DATA`, then in `../shared/data` beside the
//! repository; without them only the synthetic logs run.

use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use quadcore::logs::ulog_writer::{UlogSpec, WField, WTopic};
use quadcore::logs::{self, Column, Selection};

fn shared_ulogs() -> Vec<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut cands: Vec<PathBuf> = std::env::var_os("QUADID_SHARED_DATA").map(PathBuf::from).into_iter().collect();
    cands.push(root.join("../../shared/data"));
    for c in cands {
        let mut out = Vec::new();
        for sub in ["px4-ulog-pyulog-samples", "px4-ulog-robologs-fmuv5"] {
            if let Ok(rd) = std::fs::read_dir(c.join(sub)) {
                out.extend(rd.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "ulg")));
            }
        }
        if !out.is_empty() {
            out.sort();
            return out;
        }
    }
    Vec::new()
}

fn synthetic(n: usize) -> Vec<u8> {
    let mut s = UlogSpec::new(0);
    let t: Vec<u64> = (0..n as u64).map(|i| 1000 + 1000 * i).collect();
    s.topics.push(WTopic {
        name: "sensor_combined".into(),
        instance: 0,
        timestamps: t.clone(),
        fields: vec![
            WField::new("gyro_rad", 3, Column::F32((0..3 * n).map(|i| i as f32).collect())),
            WField::new("accelerometer_m_s2", 3, Column::F32((0..3 * n).map(|i| -(i as f32)).collect())),
            WField::new("gyro_integral_dt", 0, Column::U32((0..n as u32).collect())),
        ],
    });
    for name in ["vehicle_angular_velocity", "vehicle_torque_setpoint", "vehicle_rates_setpoint"] {
        s.topics.push(WTopic {
            name: name.into(),
            instance: 0,
            timestamps: t.clone(),
            fields: vec![WField::new("xyz", 3, Column::F32(vec![0.5; 3 * n]))],
        });
    }
    s.to_bytes().expect("valid spec")
}

fn bench_logs(c: &mut Criterion) {
    let mut g = c.benchmark_group("logs");
    g.sample_size(20);
    for p in shared_ulogs() {
        let b = std::fs::read(&p).expect("readable shared log");
        g.throughput(Throughput::Bytes(b.len() as u64));
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        g.bench_function(format!("ulog_all_topics/{name}"), |x| x.iter(|| logs::read(&b, &Selection::all()).unwrap()));
    }
    let syn = synthetic(400_000);
    g.throughput(Throughput::Bytes(syn.len() as u64));
    g.bench_function("ulog_all_topics/synthetic_400k_records_x4", |x| x.iter(|| logs::read(&syn, &Selection::all()).unwrap()));
    let three = Selection {
        topics: Some(vec!["sensor_combined".into(), "vehicle_angular_velocity".into(), "vehicle_rates_setpoint".into()]),
        ..Selection::default()
    };
    g.bench_function("ulog_3_topics/synthetic_400k_records_x4", |x| x.iter(|| logs::read(&syn, &three).unwrap()));
    let none = Selection { topics: Some(Vec::new()), ..Selection::default() };
    g.bench_function("ulog_no_topic/synthetic_400k_records_x4", |x| x.iter(|| logs::read(&syn, &none).unwrap()));
    // About the least any selection of a log without an index costs: each 64-byte line loaded
    // once, in order (the headers, which must be read to find the next, lie on most lines). The loads are independent, so this runs at the memory system's rate; the walk
    // over the message headers cannot, each header's address comes from the one before it.
    g.bench_function("one_byte_per_64_byte_line/synthetic_400k_records_x4", |x| x.iter(|| syn.iter().step_by(64).fold(0u8, |a, &v| a ^ v)));
    g.finish();
}

// -- Betaflight blackbox --

fn shared_blackbox() -> Vec<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut cands: Vec<PathBuf> = std::env::var_os("QUADID_SHARED_DATA").map(PathBuf::from).into_iter().collect();
    cands.push(root.join("../../shared/data"));
    for c in cands {
        let mut out = Vec::new();
        for sub in ["betaflight-bbl-fc-blackbox", "betaflight-bbl-plasmatree-cs110"] {
            if let Ok(rd) = std::fs::read_dir(c.join(sub)) {
                out.extend(
                    rd.flatten()
                        .map(|e| e.path())
                        .filter(|p| p.extension().is_some_and(|x| matches!(x.to_string_lossy().to_lowercase().as_str(), "bbl" | "bfl"))),
                );
            }
        }
        if !out.is_empty() {
            out.sort();
            return out;
        }
    }
    Vec::new()
}

/// Every log of every shared blackbox file, all frames decoded, in MB/s of the file.
fn bench_blackbox(c: &mut Criterion) {
    let mut g = c.benchmark_group("logs_blackbox");
    g.sample_size(20);
    for p in shared_blackbox() {
        let b = std::fs::read(&p).expect("readable shared log");
        g.throughput(Throughput::Bytes(b.len() as u64));
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        g.bench_function(format!("blackbox_every_log/{name}"), |x| {
            x.iter(|| {
                let n = logs::log_count(&b).unwrap();
                (0..n).map(|k| logs::read_log(&b, &Selection::all(), k).unwrap().topics.len()).sum::<usize>()
            })
        });
    }
    g.finish();
}

// -- ArduPilot DataFlash ------------------------------------------------------------------

fn shared_dataflash_text() -> Vec<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut cands: Vec<PathBuf> = std::env::var_os("QUADID_SHARED_DATA").map(PathBuf::from).into_iter().collect();
    cands.push(root.join("../../shared/data"));
    for c in cands {
        if let Ok(rd) = std::fs::read_dir(c.join("ardupilot-text-logs-loganalyzer")) {
            let mut out: Vec<PathBuf> = rd.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "log")).collect();
            if !out.is_empty() {
                out.sort();
                return out;
            }
        }
    }
    Vec::new()
}

/// A 400 Hz flight of `n` RATE records, IMU at the same rate and ATT at a quarter of it.
fn synthetic_dataflash(n: usize) -> Vec<u8> {
    use quadcore::logs::dataflash_writer::{DataFlashSpec, WData, WDfField, WDfMessage};
    let f =
        |name: &str, letter: u8, data: Column| WDfField { name: name.into(), letter, data: WData::Num(data), unit: None, multiplier: None };
    let t: Vec<u64> = (0..n as u64).map(|i| 1000 + 2500 * i).collect();
    let mut s = DataFlashSpec::default();
    let rate = ["RDes", "R", "ROut", "PDes", "P", "POut", "YDes", "Y", "YOut"];
    s.messages.push(WDfMessage {
        name: "RATE".into(),
        timestamps: t.clone(),
        fields: rate.iter().map(|x| f(x, b'f', Column::F32((0..n).map(|i| i as f32 * 1e-3).collect()))).collect(),
    });
    let mut imu = vec![f("I", b'B', Column::U8(vec![0; n]))];
    imu.extend(["GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ"].iter().map(|x| f(x, b'f', Column::F32(vec![0.25; n]))));
    s.messages.push(WDfMessage { name: "IMU".into(), timestamps: t.clone(), fields: imu });
    let m = n / 4;
    s.messages.push(WDfMessage {
        name: "ATT".into(),
        timestamps: t.iter().step_by(4).copied().take(m).collect(),
        fields: ["Roll", "Pitch", "Yaw"].iter().map(|x| f(x, b'c', Column::F64(vec![12.5; m]))).collect(),
    });
    s.to_bytes().expect("valid spec")
}

fn bench_dataflash(c: &mut Criterion) {
    let mut g = c.benchmark_group("dataflash");
    g.sample_size(20);
    let syn = synthetic_dataflash(200_000);
    g.throughput(Throughput::Bytes(syn.len() as u64));
    g.bench_function("bin_all_messages/synthetic_200k_records_x2.25", |x| x.iter(|| logs::read(&syn, &Selection::all()).unwrap()));
    let one = Selection { topics: Some(vec!["ATT".into()]), ..Selection::default() };
    g.bench_function("bin_1_message/synthetic_200k_records_x2.25", |x| x.iter(|| logs::read(&syn, &one).unwrap()));
    for p in shared_dataflash_text() {
        let b = std::fs::read(&p).expect("readable shared log");
        g.throughput(Throughput::Bytes(b.len() as u64));
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        g.bench_function(format!("text_all_messages/{name}"), |x| x.iter(|| logs::read(&b, &Selection::all()).unwrap()));
    }
    g.finish();
}

criterion_group!(benches, bench_logs, bench_blackbox, bench_dataflash);
criterion_main!(benches);
