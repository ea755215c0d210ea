//! Signal conditioning: trends taken off, windows and their gains. Windows are the
//! periodic ("DFT-even") forms SciPy's `get_window` gives for spectra, so a window of
//! length N repeats with period N.

/// What is taken off a signal before its spectrum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Detrend {
    /// Nothing.
    None,
    /// Its mean (SciPy's "constant").
    #[default]
    Mean,
    /// Its least-squares straight line in the sample index.
    Linear,
}

impl Detrend {
    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Mean => "mean",
            Self::Linear => "linear",
        }
    }
}

impl std::str::FromStr for Detrend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [Self::None, Self::Mean, Self::Linear]
            .into_iter()
            .find(|d| d.name() == s)
            .ok_or_else(|| format!("{s:?}: the detrendings are none, mean, linear"))
    }
}

/// `x` with its trend taken off.
pub fn detrend(x: &[f64], how: Detrend) -> Vec<f64> {
    let n = x.len() as f64;
    match how {
        Detrend::None => x.to_vec(),
        Detrend::Mean => {
            let mean = x.iter().sum::<f64>() / n;
            x.iter().map(|v| v - mean).collect()
        }
        Detrend::Linear => {
            // Centred index: the slope and the mean are then uncorrelated.
            let centre = (n - 1.0) / 2.0;
            let mean = x.iter().sum::<f64>() / n;
            let (mut sxy, mut sxx) = (0.0, 0.0);
            for (i, v) in x.iter().enumerate() {
                let u = i as f64 - centre;
                sxy += u * (v - mean);
                sxx += u * u;
            }
            let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
            x.iter()
                .enumerate()
                .map(|(i, v)| v - mean - slope * (i as f64 - centre))
                .collect()
        }
    }
}

/// A window's weights kept for reuse: which window, its length, the weights.
type CachedWindow = (Window, usize, std::rc::Rc<[f64]>);

/// A spectral window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Window {
    /// Every sample weighted 1.
    #[serde(rename = "rect")]
    Rectangular,
    /// Hann: the default for PSDs (SciPy's `welch`).
    #[default]
    #[serde(rename = "hann")]
    Hann,
    /// Flat-top (SciPy's coefficients): a tone's amplitude reads right to 0.12 %
    /// (0.01 dB) wherever it falls between bins; wide main lobe.
    #[serde(rename = "flattop")]
    FlatTop,
}

/// SciPy's flat-top coefficients (`scipy.signal.windows.flattop`).
const FLAT_TOP: [f64; 5] = [
    0.215_578_95,
    0.416_631_58,
    0.277_263_158,
    0.083_578_947,
    0.006_947_368,
];

impl Window {
    /// The n weights of the periodic window.
    pub fn coefficients(self, n: usize) -> Vec<f64> {
        let phase = |k: usize| 2.0 * std::f64::consts::PI * k as f64 / n as f64;
        (0..n)
            .map(|k| match self {
                Self::Rectangular => 1.0,
                Self::Hann => 0.5 - 0.5 * phase(k).cos(),
                Self::FlatTop => FLAT_TOP
                    .iter()
                    .enumerate()
                    .map(|(j, a)| {
                        let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
                        sign * a * (j as f64 * phase(k)).cos()
                    })
                    .sum(),
            })
            .collect()
    }

    /// [`Window::coefficients`], kept per thread for the last few lengths: spectra of
    /// many series of one length compute their window once.
    pub fn cached(self, n: usize) -> std::rc::Rc<[f64]> {
        thread_local! {
            static CACHE: std::cell::RefCell<Vec<CachedWindow>> =
                const { std::cell::RefCell::new(Vec::new()) };
        }
        CACHE.with(|cache| {
            let mut cache = cache.borrow_mut();
            if let Some((_, _, w)) = cache.iter().find(|(k, m, _)| *k == self && *m == n) {
                return w.clone();
            }
            let w: std::rc::Rc<[f64]> = self.coefficients(n).into();
            if cache.len() >= 8 {
                cache.remove(0);
            }
            cache.push((self, n, w.clone()));
            w
        })
    }

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rectangular => "rect",
            Self::Hann => "hann",
            Self::FlatTop => "flattop",
        }
    }
}

impl std::str::FromStr for Window {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [Self::Rectangular, Self::Hann, Self::FlatTop]
            .into_iter()
            .find(|w| w.name() == s)
            .ok_or_else(|| format!("{s:?}: the windows are rect, hann, flattop"))
    }
}

/// The coherent gain of window weights: their mean (a tone's amplitude is scaled by it).
pub fn coherent_gain(w: &[f64]) -> f64 {
    w.iter().sum::<f64>() / w.len() as f64
}

/// The noise (power) gain of window weights: the mean of their squares.
pub fn noise_gain(w: &[f64]) -> f64 {
    w.iter().map(|v| v * v).sum::<f64>() / w.len() as f64
}

/// Largest fraction of a series' frames that may be missing for its spectrum (the gaps
/// are bridged by straight lines).
pub const MAX_GAP_FRACTION: f64 = 0.05;

/// NaN gaps replaced by straight lines between their neighbours (ends held); all
/// zeros when nothing is known.
pub fn bridge_gaps(values: &[f64]) -> Vec<f64> {
    let known: Vec<usize> = (0..values.len())
        .filter(|&i| values[i].is_finite())
        .collect();
    let Some((&first, &last)) = known.first().zip(known.last()) else {
        return vec![0.0; values.len()];
    };
    let mut out = values.to_vec();
    let mut k = 0;
    for (i, v) in out.iter_mut().enumerate() {
        if v.is_finite() {
            continue;
        }
        *v = if i < first {
            values[first]
        } else if i > last {
            values[last]
        } else {
            while known[k + 1] < i {
                k += 1;
            }
            let (a, b) = (known[k], known[k + 1]);
            values[a] + (values[b] - values[a]) * (i - a) as f64 / (b - a) as f64
        };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_have_their_known_gains_and_trends_come_off() {
        let n = 1024;
        let hann = Window::Hann.coefficients(n);
        assert!((coherent_gain(&hann) - 0.5).abs() < 1e-12);
        assert!((noise_gain(&hann) - 0.375).abs() < 1e-12);
        let flat = Window::FlatTop.coefficients(n);
        assert!((coherent_gain(&flat) - FLAT_TOP[0]).abs() < 1e-12);
        assert_eq!(coherent_gain(&Window::Rectangular.coefficients(7)), 1.0);
        // Periodic: w[k] = w[n − k].
        assert!((hann[1] - hann[n - 1]).abs() < 1e-15 && hann[0] == 0.0);
        let line: Vec<f64> = (0..50).map(|i| 3.0 + 0.25 * i as f64).collect();
        assert!(
            detrend(&line, Detrend::Linear)
                .iter()
                .all(|v| v.abs() < 1e-12)
        );
        let d = detrend(&line, Detrend::Mean);
        assert!(d.iter().sum::<f64>().abs() < 1e-10);
        assert_eq!("flattop".parse::<Window>(), Ok(Window::FlatTop));
        assert!("hamming".parse::<Window>().is_err());
    }
}
