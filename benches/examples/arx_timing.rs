use quadbench::arx10105_data;
use quadcore::ident::{arx, arx::ArxOptions, Record, Structure};
use std::time::Instant;
fn main() {
    let (y, u) = arx10105_data(100_000, 1);
    let rec = [Record::new(&y, vec![&u])];
    let s = Structure::siso(10, 10, 5);
    for _ in 0..3 { let _ = arx(&rec, &s, &ArxOptions::default()); }
    let t = Instant::now();
    for _ in 0..20 { let _ = arx(&rec, &s, &ArxOptions::default()).unwrap(); }
    println!("arx {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / 20.0);
    let t = Instant::now();
    let mut acc = 0.0;
    for _ in 0..20 { for l in 0..41 { acc += quadcore::linalg::dot(&y[20..100_000 - 20 + l.min(0)], &u[20 - l.min(20)..100_000 - 20]); } }
    println!("41 dots {:.3} ms ({acc})", t.elapsed().as_secs_f64() * 1e3 / 20.0);
}
