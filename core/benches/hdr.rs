//! HDR merge throughput on 7-exposure brackets of 6000×4000 RGB frames: 14-bit RAW frames one
//! stop apart (target ≤ 1.5 s per merge on 2 cores), and 8-bit frames through a response curve
//! two stops apart, the bracket OpenCV's MergeDebevec took 7.8 s on (see BENCHMARKS.md).
//! Frames are made here, not decoded; each bench makes its own only when it runs.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkGroup, Criterion, SamplingMode, Throughput, measurement::WallTime};
use criterion::{criterion_group, criterion_main};
use rayon::prelude::*;

use lumitexel_core::hdr::merge::{
    DEFAULT_HIGH, DEFAULT_LOW, RawExposure, RawMergeOptions, merge_raw,
};
use lumitexel_core::hdr::merge_curve::{CurveMergeOptions, DEFAULT_LOW_BYTES, merge_curve};
use lumitexel_core::hdr::noise::SensorNoise;
use lumitexel_core::hdr::response::{REFERENCE_BYTE, ResponseCurve};
use lumitexel_core::hdr::{ExposureFrame, FrameValues};

const WIDTH: u32 = 6000;
const HEIGHT: u32 = 4000;
const FRAMES: i32 = 7;
const BLACK: f64 = 256.0;
const WHITE: f64 = 16383.0;
const SHORTEST_S: f64 = 1.0 / 1000.0;
/// The 8-bit bracket: 0.25 ms to 1.024 s, two stops apart.
const SHORTEST_BYTES_S: f64 = 0.000_25;
const GAMMA: f64 = 2.2;

/// SplitMix64: a hash of the value index, for a scene and noise without an RNG stream.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// Uniform in [0, 1) from a hash.
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// A frame of `WIDTH` × `HEIGHT` RGB values, `value(i, hash of i)` each, made in parallel rows.
fn frame<T: Default + Clone + Send>(value: impl Fn(u64, u64) -> T + Sync) -> Vec<T> {
    let row = WIDTH as usize * 3;
    let mut values = vec![T::default(); row * HEIGHT as usize];
    values.par_chunks_mut(row).enumerate().for_each(|(y, out)| {
        for (x, v) in out.iter_mut().enumerate() {
            let i = (y * row + x) as u64;
            *v = value(i, mix(i));
        }
    });
    values
}

/// Frame `k` (exposure 2^k ms) of a scene whose radiance is log-uniform over 10⁵ below the
/// shortest frame's saturation, with roughly shot-noise-sized jitter.
fn raw_frame(k: i32) -> Vec<u16> {
    let gain = SHORTEST_S * 2f64.powi(k);
    let top = 0.9 * (WHITE - BLACK) / SHORTEST_S;
    frame(|_, h| {
        let signal = top * (-unit(h) * 1e5f64.ln()).exp() * gain;
        let jitter = ((mix(h ^ k as u64) >> 40) as f64 / (1u64 << 24) as f64 - 0.5) * 2.0;
        let dn = BLACK + signal + jitter * (signal * 0.37 + 4.0).sqrt();
        dn.round().clamp(0.0, WHITE) as u16
    })
}

/// Frame `k` (exposure 0.25 ms · 4^k) of a scene log-uniform over 10⁶ whose brightest value
/// fills the shortest frame, through byte = 255 · x^(1/2.2) with half a byte of noise.
fn byte_frame(k: i32) -> Vec<u8> {
    let gain = 4f64.powi(k);
    frame(|_, h| {
        let x = (-unit(h) * 1e6f64.ln()).exp() * gain;
        let jitter = unit(mix(h ^ k as u64)) - 0.5;
        (255.0 * x.min(1.0).powf(1.0 / GAMMA) + jitter)
            .round()
            .clamp(0.0, 255.0) as u8
    })
}

/// The curve `byte_frame` uses, as the log exposure of every byte, 0 at `REFERENCE_BYTE`.
fn gamma_curve() -> ResponseCurve {
    let g = |z: f64| GAMMA * (z.max(0.25) / 255.0).ln();
    let reference = g(f64::from(REFERENCE_BYTE));
    let table = std::array::from_fn(|_| std::array::from_fn(|z| g(z as f64) - reference));
    ResponseCurve::from_log_exposure(table).expect("finite curve")
}

fn frames<'a, T>(
    data: &'a [Vec<T>],
    exposure_s: impl Fn(usize) -> f64,
    values: impl Fn(&'a [T]) -> FrameValues<'a>,
    levels: (f64, f64),
) -> Vec<ExposureFrame<'a>> {
    data.iter()
        .enumerate()
        .map(|(k, v)| ExposureFrame {
            width: WIDTH,
            height: HEIGHT,
            values: values(v),
            exposure_s: exposure_s(k),
            iso: 100,
            black_level: levels.0,
            white_level: levels.1,
            temperature_c: None,
        })
        .collect()
}

fn merge_raw_bench(group: &mut BenchmarkGroup<'_, WallTime>) {
    let mut data: Option<Vec<Vec<u16>>> = None;
    let options = RawMergeOptions {
        noise: SensorNoise {
            electrons_per_dn_iso100: 44_000.0 / 16_127.0,
            read_noise_e: 3.0,
            dark_current_e_s: 0.5,
        },
        high: DEFAULT_HIGH,
        low: DEFAULT_LOW,
    };
    group.bench_function("merge_raw_7x6000x4000", |b| {
        let data = data.get_or_insert_with(|| (0..FRAMES).map(raw_frame).collect());
        let exposures: Vec<RawExposure<'_>> = frames(
            data,
            |k| SHORTEST_S * 2f64.powi(k as i32),
            FrameValues::U16,
            (BLACK, WHITE),
        )
        .into_iter()
        .map(|frame| RawExposure { frame, dark: None })
        .collect();
        b.iter(|| black_box(merge_raw(black_box(&exposures), &options).expect("bracket merges")))
    });
}

fn merge_curve_bench(group: &mut BenchmarkGroup<'_, WallTime>) {
    let mut data: Option<Vec<Vec<u8>>> = None;
    let curve = gamma_curve();
    let options = CurveMergeOptions {
        high: DEFAULT_HIGH,
        low: DEFAULT_LOW_BYTES,
        byte_noise: 0.5,
    };
    group.bench_function("merge_curve_rgb8_7x6000x4000", |b| {
        let data = data.get_or_insert_with(|| (0..FRAMES).map(byte_frame).collect());
        let frames = frames(
            data,
            |k| SHORTEST_BYTES_S * 4f64.powi(k as i32),
            FrameValues::U8,
            (0.0, 255.0),
        );
        b.iter(|| {
            black_box(merge_curve(black_box(&frames), &curve, &options).expect("bracket merges"))
        })
    });
}

fn merge(c: &mut Criterion) {
    let mut group = c.benchmark_group("hdr");
    group
        .sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .measurement_time(Duration::from_secs(20))
        .throughput(Throughput::Elements(u64::from(WIDTH * HEIGHT)));
    merge_raw_bench(&mut group);
    merge_curve_bench(&mut group);
    group.finish();
}

criterion_group!(benches, merge);
criterion_main!(benches);
