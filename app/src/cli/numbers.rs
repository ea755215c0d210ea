//! The command line's small lists of numbers — `LO:HI` bands, `A:B` pairs, `X,Y,W,H`
//! regions, `NEAR,FAR` depths — read in one place, every number finite.

/// `N` finite numbers separated by `sep` (spaces around them allowed); None otherwise.
pub(crate) fn numbers<const N: usize>(text: &str, sep: char) -> Option<[f64; N]> {
    let v: Vec<f64> = text
        .split(sep)
        .map(|s| s.trim().parse().ok().filter(|v: &f64| v.is_finite()))
        .collect::<Option<_>>()?;
    v.try_into().ok()
}

/// Why a `LO:HI` band (Hz) is refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum BandText {
    /// Not two numbers separated by a colon.
    NotTwoNumbers,
    /// Not 0 ≤ LO < HI.
    Order,
}

/// A frequency band `LO:HI` (Hz) with 0 ≤ LO < HI: the band-pass of `dynamics` and
/// `platform`, and the temporal band of `magnify` and `track target --magnify`.
pub(crate) fn band_hz(text: &str) -> Result<(f64, f64), BandText> {
    let [lo, hi] = numbers::<2>(text, ':').ok_or(BandText::NotTwoNumbers)?;
    if !(lo >= 0.0 && hi > lo) {
        return Err(BandText::Order);
    }
    Ok((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_and_lists_are_read_or_refused() {
        assert_eq!(band_hz(" 3 : 8"), Ok((3.0, 8.0)));
        assert_eq!(band_hz("0:10"), Ok((0.0, 10.0)));
        assert_eq!(band_hz("3-8"), Err(BandText::NotTwoNumbers));
        assert_eq!(band_hz("3:8:9"), Err(BandText::NotTwoNumbers));
        assert_eq!(band_hz("inf:8"), Err(BandText::NotTwoNumbers));
        assert_eq!(band_hz("8:3"), Err(BandText::Order));
        assert_eq!(band_hz("-1:3"), Err(BandText::Order));
        assert_eq!(
            numbers::<4>("600, 320,96,96", ','),
            Some([600.0, 320.0, 96.0, 96.0])
        );
        assert_eq!(numbers::<2>("1,NaN", ','), None);
        assert_eq!(numbers::<2>("1", ','), None);
    }
}
