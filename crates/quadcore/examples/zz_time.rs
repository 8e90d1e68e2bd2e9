use quadcore::logs::{self, Selection};
use std::time::Instant;
fn main() {
    for f in std::env::args().skip(1) {
        let b = std::fs::read(&f).unwrap();
        let sel1 = Selection { topics: Some(vec!["sensor_combined".into()]), ..Selection::default() };
        let none = Selection { topics: Some(vec!["nothing".into()]), ..Selection::default() };
        for (nm, s) in [("all", Selection::all()), ("one", sel1), ("none", none)] {
            let mut best = f64::INFINITY;
            for _ in 0..20 {
                let t = Instant::now();
                let l = logs::read(&b, &s).unwrap();
                std::hint::black_box(&l);
                best = best.min(t.elapsed().as_secs_f64());
            }
            println!("{f} {nm}: {:.3} ms {:.0} MB/s", best * 1e3, b.len() as f64 / best / 1e6);
        }
    }
}
