use oscilens_core::{bal, bundle};
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let mut p = bal::parse(&text, &path).unwrap();
    let ftol: f64 = std::env::args().nth(2).map(|s| s.parse().unwrap()).unwrap_or(1e-10);
    let opts = bundle::BundleOptions { max_iterations: 500, function_tolerance: ftol, ..Default::default() };
    let r = bundle::solve(&bundle::models::BalModel, &mut p, &opts, &oscilens_core::progress::Silent).unwrap();
    println!("initial {:.6e} final {:.4} iterations {} {:?} {:.3}s", r.initial_cost, r.final_cost, r.iterations, r.termination, r.seconds);
}
