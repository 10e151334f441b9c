//! A live view for Foxglove: the Foxglove SDK's WebSocket server in the
//! bridge (`mocas run --foxglove [ADDR]`, 127.0.0.1:8765 unless told
//! otherwise), publishing
//!
//! | topic | schema | rate |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms`: `odom` → `base_link` | 50 Hz |
//! | `/mocas/cover` | `foxglove.SceneUpdate`: the base outline, each taxel a patch coloured by its force, the base wrench as an arrow | 50 Hz |
//! | `/mocas/taxels` | JSON `mocas.TaxelForces`: per-taxel force, delta and the sample they came from | 50 Hz |
//! | `/mocas/control` | JSON `mocas.ControlOutput`: the controller's base command | 50 Hz |
//! | `/mocas/health` | JSON `mocas.Health`: link and sensor health | 2 Hz |
//!
//! The view is for people: 50 Hz is as fast as a screen shows, and the 1 kHz
//! stream goes to ROS 2 and the recording. `docs/foxglove-layout.json` opens
//! the 3D view, a plot of the forces and the health.

use crate::control::ControlOutput;
use crate::geometry::{Layout, HALF_LENGTH_M, HALF_WIDTH_M};
use crate::tactile::{Health, TactileState, TAXELS};
use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, FrameTransform, FrameTransforms, Pose, Quaternion, SceneEntity, SceneUpdate,
    TextPrimitive, Vector3,
};
use foxglove::{Context, RawChannel, Schema};
use serde::Serialize;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;

/// Where the view listens unless told otherwise: loopback, Foxglove's
/// default port.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";

/// The scene's frames.
pub const BASE_FRAME: &str = "base_link";
/// The frame the base moves in.
pub const ODOM_FRAME: &str = "odom";

/// The force at which a taxel's patch is fully red, N.
pub const FULL_SCALE_N: f64 = 50.0;
/// Length of the wrench arrow per newton, m.
const ARROW_M_PER_N: f64 = 0.01;
/// Height of the cover's patches above the floor, m.
const PATCH_HEIGHT_M: f64 = 0.15;

/// Errors of the live view.
#[derive(Debug, thiserror::Error)]
pub enum FoxgloveError {
    /// The server could not start (the address is taken, say).
    #[error("Foxglove server on {address}: {source}")]
    Start {
        /// Where it was to listen.
        address: SocketAddr,
        /// Why it did not.
        source: foxglove::FoxgloveError,
    },
    /// A channel could not be made.
    #[error("Foxglove channel {topic}: {source}")]
    Channel {
        /// Its topic.
        topic: &'static str,
        /// Why.
        source: foxglove::FoxgloveError,
    },
}

/// The per-taxel message, as JSON.
#[derive(Serialize)]
struct TaxelForces<'a> {
    /// Taxel names, T1 first.
    names: &'a [String],
    /// Calibrated force per taxel, N.
    forces_n: [f64; TAXELS],
    /// Baseline deltas, counts.
    deltas: [i16; TAXELS],
    /// Sequence number of the sample.
    sequence: u32,
    /// Whether the sample is flagged invalid.
    invalid: bool,
}

fn json_channel(
    ctx: &Arc<Context>,
    topic: &'static str,
    name: &str,
    schema: &str,
) -> Result<Arc<RawChannel>, FoxgloveError> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", schema.as_bytes().to_vec()))
        .build_raw()
        .map_err(|source| FoxgloveError::Channel { topic, source })
}

/// JSON Schemas of our own messages (enough for Foxglove to list and plot
/// their fields).
const TAXELS_SCHEMA: &str = r#"{"type":"object","properties":{"names":{"type":"array","items":{"type":"string"}},"forces_n":{"type":"array","items":{"type":"number"}},"deltas":{"type":"array","items":{"type":"integer"}},"sequence":{"type":"integer"},"invalid":{"type":"boolean"}},"required":["names","forces_n","deltas","sequence","invalid"]}"#;
const CONTROL_SCHEMA: &str = r#"{"type":"object","properties":{"base_velocity":{"type":"array","items":{"type":"number"}},"arm_torque":{"type":["array","null"],"items":{"type":"number"}},"stale":{"type":"boolean"},"step":{"type":"integer"},"sequence":{"type":["integer","null"]},"device_time_us":{"type":["integer","null"]},"data_age_ms":{"type":["number","null"]}},"required":["base_velocity","stale","step"]}"#;
const HEALTH_SCHEMA: &str = r#"{"type":"object","properties":{"link_up":{"type":"boolean"},"connects":{"type":"integer"},"frames":{"type":"integer"},"lost":{"type":"integer"},"frame_rate_hz":{"type":"number"}},"required":["link_up"]}"#;

/// A unit quaternion for a rotation of `yaw` about z.
fn yaw(yaw_rad: f64) -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: (yaw_rad / 2.0).sin(),
        w: (yaw_rad / 2.0).cos(),
    }
}

fn at(x: f64, y: f64, z: f64, yaw_rad: f64) -> Option<Pose> {
    Some(Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(yaw(yaw_rad)),
    })
}

/// Green at rest, through yellow, to red at [`FULL_SCALE_N`]; grey when the
/// data cannot be trusted.
pub fn force_colour(force_n: f64, trusted: bool) -> Color {
    if !trusted {
        return Color {
            r: 0.5,
            g: 0.5,
            b: 0.5,
            a: 0.8,
        };
    }
    let t = (force_n / FULL_SCALE_N).clamp(0.0, 1.0);
    Color {
        r: (2.0 * t).min(1.0),
        g: (2.0 * (1.0 - t)).min(1.0),
        b: 0.1,
        a: 0.9,
    }
}

/// The cover as a scene: the outline, the eleven patches, the wrench arrow.
pub fn cover_scene(layout: &Layout, state: &TactileState) -> SceneUpdate {
    let trusted = state.health.link_up
        && !state.health.awaiting_hello
        && !state.health.incompatible
        && state.sample.as_ref().is_some_and(|s| !s.invalid);
    let forces = state.sample.as_ref().map(|s| s.forces_n).unwrap_or([0.0; TAXELS]);
    let mut cubes = vec![CubePrimitive {
        pose: at(0.0, 0.0, PATCH_HEIGHT_M / 2.0, 0.0),
        size: Some(Vector3 {
            x: 2.0 * HALF_LENGTH_M,
            y: 2.0 * HALF_WIDTH_M,
            z: PATCH_HEIGHT_M,
        }),
        color: Some(Color {
            r: 0.25,
            g: 0.25,
            b: 0.3,
            a: 0.5,
        }),
    }];
    let mut texts = Vec::with_capacity(TAXELS);
    for (placement, force) in layout.taxel.iter().zip(forces) {
        // The patch faces outwards: its normal is opposite the measured
        // force's direction (which points into the base).
        let angle = placement.angle_deg.to_radians();
        cubes.push(CubePrimitive {
            pose: at(placement.x_m, placement.y_m, PATCH_HEIGHT_M, angle),
            size: Some(Vector3 {
                x: 0.02,
                y: 0.16,
                z: 0.12,
            }),
            color: Some(force_colour(force, trusted)),
        });
        texts.push(TextPrimitive {
            pose: at(
                placement.x_m - 0.08 * angle.cos(),
                placement.y_m - 0.08 * angle.sin(),
                PATCH_HEIGHT_M + 0.1,
                0.0,
            ),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: Some(Color {
                r: 1.0,
                g: 1.0,
                b: 1.0,
                a: 1.0,
            }),
            text: format!("{} {:.0} N", placement.name, force),
        });
    }
    let mut arrows = Vec::new();
    if let Some(s) = state.sample.as_ref().filter(|_| trusted) {
        let magnitude = s.wrench.fx.hypot(s.wrench.fy);
        if magnitude > 0.5 {
            arrows.push(ArrowPrimitive {
                pose: at(0.0, 0.0, PATCH_HEIGHT_M + 0.05, s.wrench.fy.atan2(s.wrench.fx)),
                shaft_length: magnitude * ARROW_M_PER_N,
                shaft_diameter: 0.02,
                head_length: 0.06,
                head_diameter: 0.05,
                color: Some(Color {
                    r: 1.0,
                    g: 0.6,
                    b: 0.0,
                    a: 1.0,
                }),
            });
        }
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: None,
            frame_id: BASE_FRAME.into(),
            id: "cover".into(),
            lifetime: None,
            frame_locked: true,
            metadata: Vec::new(),
            arrows,
            cubes,
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts,
            models: Vec::new(),
        }],
    }
}

/// A running view; dropping it stops the server.
pub struct LiveView {
    /// The address it listens on (the port chosen when 0 was asked for).
    pub address: SocketAddr,
    server: Option<foxglove::WebSocketServerHandle>,
    task: tokio::task::JoinHandle<()>,
}

impl LiveView {
    /// Starts the server on `address` and a task that publishes `tactile`
    /// and `control` until either closes.
    pub async fn start(
        address: SocketAddr,
        layout: Layout,
        mut tactile: watch::Receiver<TactileState>,
        mut control: watch::Receiver<ControlOutput>,
    ) -> Result<LiveView, FoxgloveError> {
        let ctx = Context::new();
        let server = foxglove::WebSocketServer::new()
            .name("mocas")
            .context(&ctx)
            .bind(address.ip().to_string(), address.port())
            .start()
            .await
            .map_err(|source| FoxgloveError::Start { address, source })?;
        let address = SocketAddr::new(address.ip(), server.port());
        let tf = ctx.channel_builder("/tf").build::<FrameTransforms>();
        let cover = ctx.channel_builder("/mocas/cover").build::<SceneUpdate>();
        let taxels = json_channel(&ctx, "/mocas/taxels", "mocas.TaxelForces", TAXELS_SCHEMA)?;
        let control_channel = json_channel(&ctx, "/mocas/control", "mocas.ControlOutput", CONTROL_SCHEMA)?;
        let health = json_channel(&ctx, "/mocas/health", "mocas.Health", HEALTH_SCHEMA)?;
        let names: Vec<String> = layout.taxel.iter().map(|t| t.name.clone()).collect();
        let task = tokio::spawn(async move {
            let _ctx = ctx;
            let mut tick = tokio::time::interval(Duration::from_millis(20));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            let mut ticks = 0u64;
            loop {
                tick.tick().await;
                if tactile.has_changed().is_err() || control.has_changed().is_err() {
                    break;
                }
                let state = tactile.borrow_and_update().clone();
                let out = control.borrow_and_update().clone();
                // The base does not move in this frame yet: the robot's own
                // pose comes with the robot interface.
                tf.log(&FrameTransforms {
                    transforms: vec![FrameTransform {
                        timestamp: None,
                        parent_frame_id: ODOM_FRAME.into(),
                        child_frame_id: BASE_FRAME.into(),
                        translation: Some(Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
                        rotation: Some(yaw(0.0)),
                    }],
                });
                cover.log(&cover_scene(&layout, &state));
                if let Some(s) = &state.sample {
                    let message = TaxelForces {
                        names: &names,
                        forces_n: s.forces_n,
                        deltas: s.deltas,
                        sequence: s.sequence,
                        invalid: s.invalid,
                    };
                    if let Ok(bytes) = serde_json::to_vec(&message) {
                        taxels.log(&bytes);
                    }
                }
                if let Ok(bytes) = serde_json::to_vec(&out) {
                    control_channel.log(&bytes);
                }
                if ticks % 25 == 0 {
                    if let Ok(bytes) = serde_json::to_vec::<Health>(&state.health) {
                        health.log(&bytes);
                    }
                }
                ticks += 1;
            }
        });
        Ok(LiveView {
            address,
            server: Some(server),
            task,
        })
    }

    /// Stops publishing and closes the server.
    pub async fn stop(mut self) {
        self.task.abort();
        if let Some(server) = self.server.take() {
            server.stop().wait().await;
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.task.abort();
    }
}
