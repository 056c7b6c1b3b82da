//! Where the bench eye stands: `SYLVA_BENCH_EYE=fx,fz` (fractions of the
//! forest's side), or the centre.

/// (0.5, 0.5), or `SYLVA_BENCH_EYE=fx,fz`.
///
/// # Panics
/// When the variable is set to anything but two fractions in `0..=1` (a
/// bench setting, read once before any work).
pub fn bench_eye() -> (f32, f32) {
    match std::env::var("SYLVA_BENCH_EYE") {
        Ok(v) => sylva::bench::forest::parse_eye(&v).unwrap_or_else(|| {
            panic!("SYLVA_BENCH_EYE={v}: expected two fractions in 0..1, like 0.37,0.41")
        }),
        Err(_) => (0.5, 0.5),
    }
}
