//! Micro-benchmarks of the model: `cargo bench -p shared --bench plant`.
//!
//! Baselines in the same run: the slab force with a 64-point rule beside the
//! 8-point rule in use, the full plant beside the reduced one, and the frame
//! encode through postcard's own slice output and a byte-wise CRC-32 beside
//! the wire's (byte-at-a-time output, CRC sliced by 16).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use shared::force::RollGap;
use shared::params::{Lubrication, Mill};
use shared::plant::{Fidelity, Plant, PlantSpec};
use shared::resonance::PrimaryResonance;

fn spec(fidelity: Fidelity) -> PlantSpec {
    let mut s = PlantSpec { fidelity, ..PlantSpec::default() };
    // 60 µm at resonance: inside the full model's kinematic range.
    s.disturbance.p2_n = 7e4;
    s
}

fn plant_period(c: &mut Criterion) {
    let mut g = c.benchmark_group("plant_period_default_substeps");
    for (name, fidelity) in [("reduced", Fidelity::Reduced), ("full", Fidelity::Full)] {
        let mut plant = Plant::new(&spec(fidelity)).unwrap();
        // Start on the steady orbit, not at rest.
        for _ in 0..5000 {
            plant.step([0.0, 0.0]).unwrap();
        }
        g.bench_function(name, |b| b.iter(|| plant.step(black_box([0.0, 0.0])).unwrap()));
    }
    g.finish();
}

fn force(c: &mut Criterion) {
    let (mill, lub) = (Mill::default(), Lubrication::default());
    let g8 = RollGap::<8>::new(&mill, &lub).unwrap();
    let g64 = RollGap::<64>::new(&mill, &lub).unwrap();
    let mut s = g8.steady_state();
    s.y_m = 5e-5;
    s.ydot_m_s = 0.05;
    let mut g = c.benchmark_group("slab_force");
    g.bench_function("gauss_8", |b| b.iter(|| g8.forces(black_box(&s)).unwrap()));
    g.bench_function("gauss_64_baseline", |b| b.iter(|| g64.forces(black_box(&s)).unwrap()));
    g.finish();
}

fn afc(c: &mut Criterion) {
    let m = 1.44e5;
    let r =
        PrimaryResonance { alpha_1_s: 7.0, omega_rad_s: 1128.9, cubic_1_m2_s2: 1.87e16 / m, forcing_m_s2: 7.7e5 / m };
    c.bench_function("afc_1000_points", |b| {
        b.iter(|| {
            let mut n = 0;
            for i in 0..1000 {
                n += r.roots(black_box(-20.0 + 0.08 * i as f64)).len();
            }
            n
        })
    });
}

fn codec(c: &mut Criterion) {
    use shared::devices::AdcFrame;
    use shared::wire::{self, SensorFrame, WIRE_MAX};
    let frame = SensorFrame {
        seq: 12345,
        tick: 67890,
        status: shared::wire::SensorStatus::ENABLE,
        adc: AdcFrame { status: 0x010F, codes: [123456, -234567, 345, -456] }.encode(),
    };
    let mut buf = [0u8; WIRE_MAX];
    let n = wire::encode(&frame, &mut buf).unwrap();
    let bytes = buf;
    let mut g = c.benchmark_group("wire");
    g.bench_function("encode_sensor_frame", |b| b.iter(|| wire::encode(black_box(&frame), &mut buf).unwrap()));
    const BYTEWISE: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
    let mut base = [0u8; WIRE_MAX];
    g.bench_function("encode_sensor_frame_slice_bytewise_crc_baseline", |b| {
        b.iter(|| {
            let n = postcard::to_slice(black_box(&frame), &mut base[..WIRE_MAX - 4]).unwrap().len();
            let crc = BYTEWISE.checksum(&base[..n]);
            base[n..n + 4].copy_from_slice(&crc.to_le_bytes());
            n + 4
        })
    });
    g.bench_function("decode_sensor_frame", |b| {
        b.iter(|| wire::decode::<SensorFrame>(black_box(&bytes[..n])).unwrap())
    });
    let adc = AdcFrame { status: 0x010F, codes: [123456, -234567, 345, -456] };
    let adc_bytes = adc.encode();
    g.bench_function("encode_adc_frame", |b| b.iter(|| black_box(&adc).encode()));
    g.bench_function("decode_adc_frame", |b| b.iter(|| AdcFrame::decode(black_box(&adc_bytes)).unwrap()));
    g.finish();
}

criterion_group!(benches, plant_period, force, afc, codec);
criterion_main!(benches);
