//! Robust statistics shared by the stages: medians, plain and weighted.

/// The median of `values` (the upper one of an even count), `None` without any.
pub(crate) fn median(mut values: Vec<f64>) -> Option<f64> {
    let mid = values.len() / 2;
    (!values.is_empty()).then(|| *values.select_nth_unstable_by(mid, f64::total_cmp).1)
}

/// The weighted median of `(value, weight)` pairs: the first value, in increasing order, at which
/// half the total weight is reached. `None` without a positive, finite total weight.
pub(crate) fn weighted_median(mut samples: Vec<(f64, f64)>) -> Option<f64> {
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = samples.iter().map(|s| s.1).sum();
    if total <= 0.0 || !total.is_finite() {
        return None;
    }
    let mut acc = 0.0;
    samples.into_iter().find_map(|(v, w)| {
        acc += w;
        (acc >= 0.5 * total).then_some(v)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_weighted_median_is_where_half_the_weight_is_reached() {
        assert_eq!(
            weighted_median(vec![(10.0, 5.0), (1.0, 1.0), (2.0, 1.0)]),
            Some(10.0)
        );
        assert_eq!(
            weighted_median(vec![(3.0, 2.0), (1.0, 1.0), (2.0, 1.0)]),
            Some(2.0)
        );
        assert_eq!(weighted_median(vec![(1.0, 0.0)]), None);
        assert_eq!(weighted_median(Vec::new()), None);
    }

    #[test]
    fn the_median_is_the_middle_value_or_the_upper_of_two() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), Some(3.0));
        assert_eq!(median(Vec::new()), None);
    }
}
