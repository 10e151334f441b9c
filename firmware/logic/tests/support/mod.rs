//! Shared helpers: a transport that collects frames, and a simulated board
//! loop driving the real `App` at its sample period.
#![allow(dead_code)]

use mocas_firmware::mpr121::Config;
use mocas_firmware::sim::SimSensor;
use mocas_firmware::{Action, App};
use mocas_protocol::frame::MAX_DEVICE_BODY_LEN;
use mocas_protocol::{Deframer, DeviceMessage, Event, ResetCause, Sample};

pub use mocas_firmware::sim::Wire;

pub struct Board {
    pub app: App<SimSensor>,
    pub wire: Wire,
    pub now_us: u64,
    deframer: Deframer<DeviceMessage, MAX_DEVICE_BODY_LEN>,
    pub messages: Vec<DeviceMessage>,
}

impl Board {
    pub fn new(config: Config) -> Self {
        Self::with_sensor(SimSensor::new(0.5, 7), config)
    }

    pub fn with_sensor(sensor: SimSensor, config: Config) -> Self {
        let mut board = Board {
            app: App::new(sensor, config, 0),
            wire: Wire::default(),
            now_us: 0,
            deframer: Deframer::new(),
            messages: Vec::new(),
        };
        board.app.start(ResetCause::PowerOn, &mut board.wire);
        board.collect();
        board.start_up();
        board
    }

    /// Runs sample periods until the start-up ends with the hello (the
    /// configuration writes and the wait for data take a few periods), at
    /// most a second; the Boot event and the hello stay in `messages`.
    pub fn start_up(&mut self) {
        for _ in 0..1000 {
            if self.messages.iter().any(|m| matches!(m, DeviceMessage::Hello(_))) {
                return;
            }
            self.run_ms(1);
        }
        panic!("no hello within a second of start-up");
    }

    pub fn sensor(&mut self) -> &mut SimSensor {
        self.app.sensor_mut().bus_mut()
    }

    /// Runs `ms` sample periods.
    pub fn run_ms(&mut self, ms: u64) {
        let period = u64::from(self.app.sample_period_us());
        let end = self.now_us + ms * 1000;
        while self.now_us + period <= end {
            self.now_us += period;
            let now = self.now_us;
            self.sensor().advance_to(now);
            self.app.tick(now as u32, &mut self.wire);
        }
        self.collect();
    }

    pub fn command(&mut self, bytes: &[u8]) -> Action {
        let action = self.app.on_bytes(bytes, &mut self.wire);
        self.collect();
        action
    }

    fn collect(&mut self) {
        let bytes = std::mem::take(&mut self.wire.bytes);
        for m in self.deframer.feed(&bytes) {
            self.messages.push(m.expect("the firmware only sends valid frames"));
        }
    }

    pub fn take(&mut self) -> Vec<DeviceMessage> {
        std::mem::take(&mut self.messages)
    }

    pub fn samples(messages: &[DeviceMessage]) -> Vec<Sample> {
        messages
            .iter()
            .filter_map(|m| match m {
                DeviceMessage::Sample(s) => Some(s.clone()),
                _ => None,
            })
            .collect()
    }

    pub fn events(messages: &[DeviceMessage]) -> Vec<Event> {
        messages
            .iter()
            .filter_map(|m| match m {
                DeviceMessage::Event(e) => Some(e.clone()),
                _ => None,
            })
            .collect()
    }

    /// Runs until a baseline is locked (at most a second).
    pub fn settle(&mut self) {
        for _ in 0..100 {
            self.run_ms(10);
            let done = Self::events(&self.messages)
                .iter()
                .any(|e| matches!(e, Event::BaselineCaptured { .. }));
            if done {
                self.take();
                return;
            }
        }
        panic!("no baseline within a second");
    }
}

pub fn encode_command(command: &mocas_protocol::Command) -> Vec<u8> {
    let mut out = [0u8; mocas_protocol::MAX_COMMAND_FRAME_LEN];
    let n = mocas_protocol::encode_command_frame(command, &mut out);
    out[..n].to_vec()
}
