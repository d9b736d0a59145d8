//! Property: over random selections of MH6's DH(-) parameters (tool near axis 6, so theta6 is
//! weak) and random bounds, the trust region ends no clearly higher than Levenberg-Marquardt from
//! the same start, and neither claims convergence with a clearly non-zero projected gradient.
//!
//! "No higher" at all is not a theorem: with very tight bounds the problem has several KKT points
//! and both methods may stop, honestly, at different ones (the saved case with 0.02 widths: TR
//! at 0.03260, LM at 0.03220, both with nothing left to gain in their boxes). So TR may end at
//! most 2% above LM; a TR that stalls short of a minimum fails `assert_honest` or this bound.
//! The cases come from a fixed seed, so a run is repeatable; the saved regressions run first.

use super::assert_honest;
use super::weak::weak_theta6;
use crate::calib::kinematics::ParamKind;
use crate::calib::params::ModelKind;
use crate::calib::solve::{Control, Settings, lm, tr};
use proptest::prelude::*;

/// The DH(-) selection of MH6 with the tool off axis 6 (10 parameters).
const KINDS: [ParamKind; 10] = [
    ParamKind::A(0),
    ParamKind::A(1),
    ParamKind::Theta(1),
    ParamKind::A(2),
    ParamKind::Theta(2),
    ParamKind::D(3),
    ParamKind::Theta(3),
    ParamKind::Theta(4),
    ParamKind::D(5),
    ParamKind::Theta(5),
];

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x6b69_6e63_616c),
        ..ProptestConfig::default()
    })]

    #[test]
    fn trust_region_ends_no_higher_than_levenberg_marquardt_and_neither_claims_false_convergence(
        mask in 1u32..(1 << 10),
        widths in prop::collection::vec(0.02f64..3.0, 10),
        seed in 0u64..6,
        range in prop::sample::select(vec![10.0, 30.0, 75.0]),
    ) {
        // Half-widths in mm or degrees, from very tight to wider than the repaired scenario.
        let overrides = KINDS.iter().copied().zip(widths).collect();
        let (mut p, x0, b) = weak_theta6(seed, ModelKind::DhMinus, mask, overrides, range);
        let s = Settings::default();
        let t = tr::minimize(&mut p, &x0, &b, &s, Control::default());
        let l = lm::minimize(&mut p, &x0, &b, &s, Control::default());
        assert_honest(&mut p, &t, &b);
        assert_honest(&mut p, &l, &b);
        prop_assert!(
            t.cost <= l.cost * 1.02 + 1e-12,
            "TR {:?} after {} at {:e}, LM {:?} after {} at {:e}",
            t.termination, t.iterations, t.cost, l.termination, l.iterations, l.cost
        );
    }
}
