//! The paper's own figures, for the report to set beside ours: Cao et al. (2023), supplementary table
//! "Mean Square error of predicted surge by operator networks with different initial conditions" (our
//! "table S1": mean and standard deviation over three trials, cases 1-10) and table "The training times
//! of the network to approximate the surge for all cases (seconds)". Values copied from the paper's
//! LaTeX source (shared/paper/cao-et-al-neural-operators-floating-structures.tex); a dash in the paper
//! (a kind not run for cases 6-10) is `None`. Heave, pitch and tension appear only as bar charts in the
//! paper (its Fig. 5 and 7), so there are no published numbers for them.

/// (mean, std) per case 1..=10; `None` where the paper has a dash.
type PerCase<T> = [Option<T>; 10];

// The tables below list cases 1-5 on a row and cases 6-10 on the next, as the paper's tables do.
const N: Option<(f64, f64)> = None;
const fn s(mean: f64, std: f64) -> Option<(f64, f64)> {
    Some((mean, std))
}

/// (kind, [(mean, std); cases 1..=10]) surge test MSE.
#[rustfmt::skip]
pub const SURGE_MSE: [(&str, PerCase<(f64, f64)>); 9] = [
    ("deeponet", [
        s(2.87e-2, 3.04e-3), s(3.16e-2, 3.27e-3), s(2.99e-1, 4.73e-3), s(1.14e-1, 6.66e-3), s(9.91e-2, 5.06e-3),
        N, N, N, N, N,
    ]),
    ("pod-deeponet", [
        s(1.50e-2, 1.99e-3), s(3.26e-2, 4.57e-3), s(1.32e-1, 8.08e-3), s(7.38e-2, 2.32e-2), s(3.58e-2, 3.82e-3),
        N, N, N, N, N,
    ]),
    ("deeponet-history", [
        s(4.43e-4, 2.43e-4), s(2.00e-3, 8.56e-4), s(1.55e-3, 9.07e-5), s(9.91e-4, 3.76e-5), s(7.32e-4, 1.19e-4),
        s(3.22e-3, 4.89e-4), s(6.31e-2, 1.50e-3), s(1.80e-3, 5.89e-4), s(1.27e-3, 1.32e-4), s(1.22e-3, 2.52e-5),
    ]),
    ("sa-deeponet", [
        s(2.00e-2, 4.93e-4), s(2.80e-2, 1.94e-2), s(7.43e-2, 1.13e-2), s(9.18e-3, 7.16e-4), s(8.34e-3, 1.74e-3),
        N, N, N, N, N,
    ]),
    ("w-deeponet", [
        s(2.43e-2, 1.76e-3), s(8.43e-3, 5.15e-4), s(2.91e-1, 3.59e-2), s(8.16e-3, 9.15e-4), s(6.07e-3, 6.50e-4),
        s(4.15e-2, 3.03e-3), s(6.55e-2, 6.18e-3), s(3.43e-1, 2.46e-2), s(5.92e-2, 1.31e-3), s(3.75e-2, 5.97e-3),
    ]),
    ("fno", [
        s(3.39e-3, 9.54e-5), s(5.03e-4, 4.79e-5), s(9.36e-3, 1.31e-3), s(3.11e-3, 2.17e-4), s(1.93e-3, 5.13e-5),
        s(3.14e-2, 5.60e-3), s(7.72e-2, 5.22e-3), s(9.55e-2, 4.73e-4), s(3.98e-2, 4.88e-4), s(1.08e-3, 2.98e-4),
    ]),
    ("wno", [
        s(3.65e-2, 1.17e-3), s(1.07e-1, 4.00e-3), s(1.81e-1, 1.73e-2), s(2.36e-2, 4.36e-4), s(1.68e-2, 7.09e-4),
        s(1.39e-1, 1.04e-2), s(4.40e-1, 2.52e-3), s(3.74e-1, 6.43e-3), s(1.35e-1, 2.15e-2), s(1.23e-1, 1.74e-2),
    ]),
    ("sa-wno", [
        s(1.49e-2, 1.53e-4), s(1.03e-2, 2.06e-3), s(3.97e-2, 1.13e-3), s(8.83e-3, 7.45e-4), s(8.06e-3, 5.12e-4),
        s(6.22e-2, 6.21e-3), s(1.05e-1, 1.27e-2), s(3.30e-1, 1.42e-2), s(5.87e-2, 4.60e-3), s(4.98e-2, 3.61e-3),
    ]),
    ("gru", [
        s(2.69e-3, 4.04e-5), s(7.42e-2, 2.65e-4), s(4.24e-1, 1.15e-3), s(1.73e-1, 1.15e-3), s(5.07e-2, 2.08e-4),
        s(1.57e-1, 7.64e-3), s(4.29e-1, 1.74e-2), s(4.23e-1, 6.00e-3), s(3.57e-1, 3.06e-3), s(2.99e-1, 4.62e-2),
    ]),
];

/// (kind, seconds for cases 1..=10) surge training time as published (their hardware, full budgets).
#[rustfmt::skip]
pub const SURGE_TRAIN_S: [(&str, PerCase<f64>); 9] = [
    ("deeponet", [
        Some(651_157.0), Some(1_376_428.0), Some(558_278.0), Some(348_916.0), Some(419_246.0),
        None, None, None, None, None,
    ]),
    ("pod-deeponet", [
        Some(23_712.0), Some(31_750.0), Some(24_327.0), Some(20_013.0), Some(23_781.0),
        None, None, None, None, None,
    ]),
    ("deeponet-history", [
        Some(1_571_231.0), Some(1_388_057.0), Some(41_823.0), Some(1_386_504.0), Some(1_401_539.0),
        Some(1_477_188.0), Some(885_361.0), Some(48_214.0), Some(1_471_251.0), Some(1_550_089.0),
    ]),
    ("sa-deeponet", [
        Some(6_337_139.0), Some(6_290_858.0), Some(5_668_849.0), Some(6_202_152.0), Some(6_301_864.0),
        None, None, None, None, None,
    ]),
    ("w-deeponet", [
        Some(627_445.0), Some(669_708.0), Some(35_691.0), Some(640_662.0), Some(644_568.0),
        Some(808_109.0), Some(1_013_005.0), Some(53_047.0), Some(1_655_794.0), Some(4_835_658.0),
    ]),
    ("fno", [
        Some(1_230.0), Some(2_425.0), Some(191.0), Some(2_799.0), Some(3_765.0),
        Some(1_763.0), Some(4_002.0), Some(245.0), Some(4_030.0), Some(7_252.0),
    ]),
    ("wno", [
        Some(8_055.0), Some(15_718.0), Some(1_116.0), Some(15_699.0), Some(23_572.0),
        Some(8_367.0), Some(16_850.0), Some(1_177.0), Some(17_942.0), Some(26_102.0),
    ]),
    ("sa-wno", [
        Some(7_770.0), Some(15_455.0), Some(2_120.0), Some(16_295.0), Some(24_758.0),
        Some(8_181.0), Some(14_955.0), Some(1_791.0), Some(13_323.0), Some(25_713.0),
    ]),
    ("gru", [
        Some(4_380.0), Some(22_712.0), Some(1_511.0), Some(23_200.0), Some(31_891.0),
        Some(4_818.0), Some(20_911.0), Some(1_490.0), Some(22_901.0), Some(30_771.0),
    ]),
];

/// The paper's surge MSE (mean, std) of `kind` in `case`.
pub fn surge_mse(kind: &str, case: u8) -> Option<(f64, f64)> {
    SURGE_MSE
        .iter()
        .find(|(k, _)| *k == kind)
        .and_then(|(_, v)| v.get(case as usize - 1).copied().flatten())
}

/// The paper's surge training time (s) of `kind` in `case`.
pub fn surge_train_s(kind: &str, case: u8) -> Option<f64> {
    SURGE_TRAIN_S
        .iter()
        .find(|(k, _)| *k == kind)
        .and_then(|(_, v)| v.get(case as usize - 1).copied().flatten())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spot_values_match_the_paper() {
        assert_eq!(surge_mse("fno", 2), Some((5.03e-4, 4.79e-5)));
        assert_eq!(surge_mse("deeponet-history", 10), Some((1.22e-3, 2.52e-5)));
        assert_eq!(surge_mse("deeponet", 6), None);
        assert_eq!(surge_train_s("gru", 9), Some(22_901.0));
        assert_eq!(surge_train_s("sa-deeponet", 3), Some(5_668_849.0));
    }
}
