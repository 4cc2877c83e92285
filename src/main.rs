use floatdrop::config::Problem;
use floatdrop::reference::{ReferenceOptions, solve};

fn main() {
    let p = Problem::worked_example();
    let n: usize = std::env::args().nth(1).map(|a| a.parse().unwrap()).unwrap_or(200);
    let reps = 30;
    let t = std::time::Instant::now();
    for _ in 0..reps {
        let s = solve(&p.parameters, &ReferenceOptions::new([n; 3])).unwrap();
        std::hint::black_box(s.x);
    }
    println!("N={n}: {:?} per solve", t.elapsed() / reps);
}
