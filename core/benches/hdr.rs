//! HDR merge throughput: a 7-exposure bracket of 6000×4000 RGB 14-bit RAW frames, one stop
//! apart, merged into radiance and variance (no darks). Target: ≤ 1.5 s per merge on 2 cores.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use rayon::prelude::*;

use lumitexel_core::hdr::merge::{
    DEFAULT_HIGH, DEFAULT_LOW, RawExposure, RawMergeOptions, merge_raw,
};
use lumitexel_core::hdr::noise::SensorNoise;
use lumitexel_core::hdr::{ExposureFrame, FrameValues};

const WIDTH: u32 = 6000;
const HEIGHT: u32 = 4000;
const FRAMES: i32 = 7;
const BLACK: f64 = 256.0;
const WHITE: f64 = 16383.0;
const SHORTEST_S: f64 = 1.0 / 1000.0;

/// SplitMix64: a hash of the value index, for a scene and noise without an RNG stream.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// Frame `k` (exposure 2^k ms) of a scene whose radiance is log-uniform over 10⁵ below the
/// shortest frame's saturation, with roughly shot-noise-sized jitter.
fn frame_values(k: i32) -> Vec<u16> {
    let gain = SHORTEST_S * 2f64.powi(k);
    let top = 0.9 * (WHITE - BLACK) / SHORTEST_S;
    let row = WIDTH as usize * 3;
    let mut values = vec![0u16; row * HEIGHT as usize];
    values.par_chunks_mut(row).enumerate().for_each(|(y, out)| {
        for (x, v) in out.iter_mut().enumerate() {
            let i = (y * row + x) as u64;
            let h = mix(i);
            let u = (h >> 11) as f64 / (1u64 << 53) as f64;
            let radiance = top * (-u * 1e5f64.ln()).exp();
            let signal = radiance * gain;
            let jitter = ((mix(h ^ k as u64) >> 40) as f64 / (1u64 << 24) as f64 - 0.5) * 2.0;
            let dn = BLACK + signal + jitter * (signal * 0.37 + 4.0).sqrt();
            *v = dn.round().clamp(0.0, WHITE) as u16;
        }
    });
    values
}

fn merge(c: &mut Criterion) {
    let data: Vec<Vec<u16>> = (0..FRAMES).map(frame_values).collect();
    let exposures: Vec<RawExposure<'_>> = data
        .iter()
        .enumerate()
        .map(|(k, values)| RawExposure {
            frame: ExposureFrame {
                width: WIDTH,
                height: HEIGHT,
                values: FrameValues::U16(values),
                exposure_s: SHORTEST_S * 2f64.powi(k as i32),
                iso: 100,
                black_level: BLACK,
                white_level: WHITE,
                temperature_c: None,
            },
            dark: None,
        })
        .collect();
    let options = RawMergeOptions {
        noise: SensorNoise {
            electrons_per_dn_iso100: 44_000.0 / 16_127.0,
            read_noise_e: 3.0,
            dark_current_e_s: 0.5,
        },
        high: DEFAULT_HIGH,
        low: DEFAULT_LOW,
    };
    let mut group = c.benchmark_group("hdr");
    group
        .sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .measurement_time(Duration::from_secs(20))
        .throughput(Throughput::Elements(u64::from(WIDTH * HEIGHT)));
    group.bench_function("merge_raw_7x6000x4000", |b| {
        b.iter(|| black_box(merge_raw(black_box(&exposures), &options).expect("bracket merges")))
    });
    group.finish();
}

criterion_group!(benches, merge);
criterion_main!(benches);
