use realfft::RealFftPlanner;

/// Single-sided amplitude spectrum of `signal` sampled at `fs` Hz.
///
/// Returns the bin frequencies `k * fs / N` for `k = 0..=N/2` and the amplitudes
/// `|X(k)| * 2 / N`, so a sine of amplitude `A` on a bin reads `A`. The DC bin and (for even `N`)
/// the Nyquist bin have no mirror image and are scaled by `1 / N` instead. No window is applied.
/// An empty signal gives two empty vectors.
pub fn amplitude_spectrum(signal: &[f64], fs: f64) -> (Vec<f64>, Vec<f64>) {
    let n = signal.len();
    if n == 0 {
        return (Vec::new(), Vec::new());
    }
    let fft = RealFftPlanner::<f64>::new().plan_fft_forward(n);
    let mut input = signal.to_vec();
    let mut output = fft.make_output_vec();
    fft.process(&mut input, &mut output)
        .expect("buffers come from the plan, so their lengths match");
    let scale = 2.0 / n as f64;
    let amps = output
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let unmirrored = k == 0 || (n.is_multiple_of(2) && k == n / 2);
            c.norm() * if unmirrored { scale / 2.0 } else { scale }
        })
        .collect();
    let freqs = (0..output.len())
        .map(|k| k as f64 * fs / n as f64)
        .collect();
    (freqs, amps)
}
