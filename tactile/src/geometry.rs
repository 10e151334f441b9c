//! Where the taxels sit on the base and the planar wrench they produce
//! (paper eq. 4 and 5).
//!
//! Base frame: origin at the chassis centre, x forward, y left, z up. Each
//! taxel measures a normal force along its own x axis, which points into the
//! base; `angle_deg` is that axis's direction in the base frame.
//!
//! Default layout (ours: the paper publishes no coordinates): a SUMMIT-XL
//! STEEL chassis of about 0.72 × 0.58 m; T1–T4 along the left side rear to
//! front (T4 at the front-left corner), T5–T7 across the front left to right
//! (T6 on the x axis), T8–T11 along the right side rear to front (T8 at the
//! rear-right corner), the layout of the paper's Fig. 2e.

use crate::tactile::{Wrench, TAXELS};
use serde::{Deserialize, Serialize};

/// One taxel's placement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaxelPlacement {
    /// Label, "T1".."T11".
    pub name: String,
    /// Position in the base frame, m.
    pub x_m: f64,
    /// Position in the base frame, m.
    pub y_m: f64,
    /// Direction of the measured force (the taxel's x axis), degrees from
    /// the base x axis, counter-clockwise.
    pub angle_deg: f64,
}

/// The whole cover.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Layout {
    /// Eleven placements, T1 first.
    pub taxel: Vec<TaxelPlacement>,
}

/// Half the chassis length and width of the default layout, m.
pub const HALF_LENGTH_M: f64 = 0.36;
/// Half the chassis width, m.
pub const HALF_WIDTH_M: f64 = 0.29;

impl Default for Layout {
    fn default() -> Self {
        let side = [-0.27, -0.09, 0.09, 0.27];
        let mut taxel = Vec::with_capacity(TAXELS);
        for (i, x) in side.iter().enumerate() {
            // Left side: a push from the left points to −y.
            taxel.push(TaxelPlacement {
                name: format!("T{}", i + 1),
                x_m: *x,
                y_m: HALF_WIDTH_M,
                angle_deg: -90.0,
            });
        }
        for (i, y) in [0.19, 0.0, -0.19].iter().enumerate() {
            // Front: a push points to −x.
            taxel.push(TaxelPlacement {
                name: format!("T{}", i + 5),
                x_m: HALF_LENGTH_M,
                y_m: *y,
                angle_deg: 180.0,
            });
        }
        for (i, x) in side.iter().enumerate() {
            // Right side: a push points to +y.
            taxel.push(TaxelPlacement {
                name: format!("T{}", i + 8),
                x_m: *x,
                y_m: -HALF_WIDTH_M,
                angle_deg: 90.0,
            });
        }
        Layout { taxel }
    }
}

/// The layout reduced to what the wrench needs, precomputed.
#[derive(Clone, Debug, PartialEq)]
pub struct WrenchMap {
    /// Per taxel: the wrench of one newton, `[cos φ, sin φ, x sin φ − y cos φ]`.
    unit: [[f64; 3]; TAXELS],
}

impl WrenchMap {
    /// From a validated layout of eleven taxels.
    pub fn new(layout: &Layout) -> Self {
        let mut unit = [[0.0; 3]; TAXELS];
        for (u, t) in unit.iter_mut().zip(&layout.taxel) {
            let (s, c) = t.angle_deg.to_radians().sin_cos();
            // R(φ)·[F, 0] = F·(cos φ, sin φ); r × that = F·(x sin φ − y cos φ).
            *u = [c, s, t.x_m * s - t.y_m * c];
        }
        WrenchMap { unit }
    }

    /// The base wrench of per-taxel normal forces (paper eq. 4).
    #[inline]
    pub fn wrench(&self, forces_n: &[f64; TAXELS]) -> Wrench {
        let mut w = [0.0; 3];
        for (u, f) in self.unit.iter().zip(forces_n) {
            w[0] += u[0] * f;
            w[1] += u[1] * f;
            w[2] += u[2] * f;
        }
        Wrench {
            fx: w[0],
            fy: w[1],
            mz: w[2],
        }
    }
}
