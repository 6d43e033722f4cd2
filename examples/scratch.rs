use flexsim::*;
fn main() {
    let m = model::AircraftModel::load_named(std::path::Path::new("aircraft"), "conf1").unwrap();
    let mut c = coupled::CoupledModel::new(&m, m.damping_stable.clone(), flex::Level::Dynamic).unwrap();
    c.thrust = rigid::ThrustCoupling::BodyAxis;
    let poles = analysis::analyse(&c).unwrap().poles;
    let recs: Vec<replay::Recording> = ["rigid","quasi-static","dynamic"].iter().map(|l| replay::Recording::parse(&std::fs::read_to_string(format!("runs/conf1_elevator_doublet-{l}.csv")).unwrap()).unwrap()).collect();
    let runs: Vec<(&str, &replay::Recording)> = ["rigid","quasi-static","dynamic"].into_iter().zip(recs.iter()).collect();
    let s = study::summarize("test", &runs, &poles).unwrap();
    println!("{}", s.markdown());
}
