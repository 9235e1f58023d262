//! Helpers shared by the integration tests (`use crate::common;`).

/// The distance of the Floquet multiplier nearest the unit circle from it: two methods' stability
/// verdicts are compared only where this exceeds their accuracy (a multiplier within 1e-6 of the
/// circle is a bifurcation, where either verdict is right).
pub fn unit_circle_margin(multipliers: &[(f64, f64)]) -> f64 {
    multipliers
        .iter()
        .map(|m| (m.0.hypot(m.1) - 1.0).abs())
        .fold(1.0, f64::min)
}

/// The committed crank TID design study (studies/tid_design.toml).
pub fn crank_tid_study() -> crank_inerter::study::system_design::SystemDesignSpec {
    use crank_inerter::study::StudyFile;
    let Ok(StudyFile::SystemDesign(spec)) = StudyFile::read("studies/tid_design.toml".as_ref())
    else {
        panic!("studies/tid_design.toml is a system design study");
    };
    *spec
}

/// Its design problem.
pub fn crank_tid() -> crank_inerter::optimise::SystemDesign {
    crank_tid_study()
        .problem()
        .expect("the committed problem is valid")
}
