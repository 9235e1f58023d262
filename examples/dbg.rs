use crank_inerter::continuation::{self, ContinuationOptions};
use crank_inerter::hb::{FrcRequest, HbProblem};
use crank_inerter::model::NondimIsolator;
fn main() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let req = FrcRequest { omega_min: 0.1, omega_max: 10.0, dead_point_margin: 0.01 };
    let mut p = HbProblem::new(&iso, 16, req.limits(&iso), 0).unwrap();
    let mut o = ContinuationOptions::default();
    o.p_min = 0.1; o.p_max = 10.0;
    let mut x0 = vec![0.0; 33]; x0[1] = 0.05;
    let b = continuation::trace(&mut p, &x0, 0.1, 1.0, &o).unwrap();
    for e in &b.events { println!("{:?} after {} p={} mon={:?}", e.kind, e.after, e.point.p, e.point.monitors); }
    println!("{:?}", b.end);
    let n = b.points.len();
    for q in &b.points[n-4..] { println!("p={} mon={:?}", q.p, q.monitors); }
}
