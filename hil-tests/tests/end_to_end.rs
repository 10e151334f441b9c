//! USART1 bytes from the firmware in simavr through the host's decoder and
//! calibration: the forces come back as applied.
use mocas_hil::board::{SimTarget, Target};
use mocas_hil::scenarios;
use mocas_host::pipeline::calibration::{Calibration, Model};
use mocas_host::pipeline::frames::FrameDecoder;
use mocas_host::pipeline::geometry::{Layout, WrenchMap};
use std::time::Instant;

#[test]
fn forces_applied_in_the_model_come_out_of_the_host() {
    let mut target = SimTarget::boot(31);
    scenarios::settle(&mut target, 2000);

    // The calibration a force rig would give for this foam: the model's own
    // counts at known forces (what `mocas calibrate` fits).
    let sensor = target.sim.sensor();
    let models: Vec<Model> = (0..11)
        .map(|e| Model::PiecewiseLinear {
            points: (0..=15)
                .map(|k| [sensor.predicted_delta(e, 10.0 * k as f64), 10.0 * k as f64])
                .collect(),
        })
        .collect();
    let rig = Calibration::new(models, 2.0, 150.0);
    let layout = Layout::default();

    let applied = [(0usize, 30.0), (5, 60.0), (9, 15.0)];
    for (e, f) in applied {
        target.push(e, f);
    }
    target.run_ms(100);
    target.take();
    // The host uses no sample before a compatible hello: ask for one, as
    // the bridge does when it connects (the boot hello was taken above).
    target.send(&mocas_host::bridge::command_frame(
        &mocas_protocol::Command::RequestInfo,
    ));
    target.run_ms(200);
    let bytes = target.sim.take_output();
    for (name, calibration, tolerance) in [
        ("rig", rig, 2.0),
        ("paper default", Calibration::default(), 0.15 * 60.0),
    ] {
        let mut decoder = FrameDecoder::new(calibration, WrenchMap::new(&layout));
        let mut samples = Vec::new();
        let raw: Vec<u8> = bytes.iter().map(|&(_, b)| b).collect();
        decoder.feed(&raw, Instant::now(), |s| samples.push(s), |_| {});
        assert!(samples.len() > 150, "{name}: {} samples", samples.len());
        assert_eq!(decoder.health().errors.total(), 0);
        let last = samples.last().unwrap();
        assert!(!last.invalid);
        for e in 0..11 {
            let want = applied.iter().find(|(i, _)| *i == e).map(|(_, f)| *f).unwrap_or(0.0);
            let got = last.forces_n[e];
            assert!(
                (got - want).abs() <= tolerance,
                "{name}: T{} {got:.2} N, applied {want} N",
                e + 1
            );
        }
        // And the wrench is the layout's sum of what was applied.
        let mut applied_forces = [0.0; 11];
        for (e, f) in applied {
            applied_forces[e] = f;
        }
        let expected = WrenchMap::new(&layout).wrench(&applied_forces);
        let w = last.wrench;
        let scale = if name == "rig" { 3.0 } else { 12.0 };
        assert!(
            (w.fx - expected.fx).abs() < scale && (w.fy - expected.fy).abs() < scale,
            "{name}: {w:?} vs {expected:?}"
        );
        assert!(
            (w.mz - expected.mz).abs() < scale * 0.5,
            "{name}: {w:?} vs {expected:?}"
        );
    }
}
