//! One joint frame of the arm at a given angle, with the operations the
//! model's passes need written out for its structure.
//!
//! Every joint of the model turns about the z axis of its own frame, and
//! each frame sits in its parent as a fixed frame change `(E, p)` followed
//! by `Rz(q)` (`JointShape`, built from the description by
//! [`super::urdf`]). On the Franka arms `E` is a turn of 0 or ±π/2 about x,
//! so a rotation between neighbouring frames is a turn about z (four
//! products) followed by a signed swap of two axes (no product at all), and
//! the offset has at most two non-zero coordinates; other descriptions get
//! the general rotation. `JointFrame` holds the joint's sine and cosine
//! (computed once, by [`sin_cos`]) and applies these rotations to vectors
//! and symmetric inertia tensors without forming a matrix.

use nalgebra::{Matrix3, Vector3};

/// The fixed rotation `E` of a joint frame in its parent (before the
/// joint's own turn).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Turn {
    /// E = 1, with the offset's y zero.
    Zero,
    /// E = Rx(−π/2): parent (x, y, z) = child-side (x, z, −y); offset's z zero.
    MinusQuarter,
    /// E = Rx(+π/2): parent (x, y, z) = child-side (x, −z, y); offset's z zero.
    PlusQuarter,
    /// Any other rotation, by rows (`parent = E · child`).
    General([[f64; 3]; 3]),
}

/// Entries this close to 0 or ±1 are taken as exact when a fixed frame
/// change is recognised as an axis swap (descriptions print π/2 to 16
/// digits, which leaves cosines of 1e−16).
const SNAP: f64 = 1e-12;

fn snapped(x: f64) -> f64 {
    for t in [0.0, 1.0, -1.0] {
        if (x - t).abs() < SNAP {
            return t;
        }
    }
    x
}

/// The fixed part of one joint's frame in its parent's: `parent ← child`
/// is `(E, p) · Rz(q)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct JointShape {
    pub turn: Turn,
    /// The joint frame's origin in the parent.
    pub p: [f64; 3],
}

impl JointShape {
    /// From the fixed rotation (child → parent) and origin; rotations
    /// within [`SNAP`] of 1 or Rx(±π/2) become the exact swaps.
    pub(crate) fn new(rotation: &Matrix3<f64>, origin: &Vector3<f64>) -> JointShape {
        let r = rotation.map(snapped);
        let p = [snapped(origin.x), snapped(origin.y), snapped(origin.z)];
        let is = |m: [f64; 9]| r == Matrix3::from_row_slice(&m);
        let turn = if is([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]) && p[1] == 0.0 {
            Turn::Zero
        } else if is([1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0]) && p[2] == 0.0 {
            Turn::MinusQuarter
        } else if is([1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0]) && p[2] == 0.0 {
            Turn::PlusQuarter
        } else {
            let row = |i: usize| [r[(i, 0)], r[(i, 1)], r[(i, 2)]];
            Turn::General([row(0), row(1), row(2)])
        };
        JointShape { turn, p }
    }

    /// The fixed rotation as a matrix.
    pub(crate) fn rotation(&self) -> Matrix3<f64> {
        let x = self.turn.rotate([1.0, 0.0, 0.0]);
        let y = self.turn.rotate([0.0, 1.0, 0.0]);
        let z = self.turn.rotate([0.0, 0.0, 1.0]);
        Matrix3::new(x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2])
    }
}

impl Turn {
    /// `E · u`.
    #[inline(always)]
    fn rotate(self, u: [f64; 3]) -> [f64; 3] {
        match self {
            Turn::Zero => u,
            Turn::MinusQuarter => [u[0], u[2], -u[1]],
            Turn::PlusQuarter => [u[0], -u[2], u[1]],
            Turn::General(m) => [dot(m[0], u), dot(m[1], u), dot(m[2], u)],
        }
    }

    /// `Eᵀ · u`.
    #[inline(always)]
    fn unrotate(self, u: [f64; 3]) -> [f64; 3] {
        match self {
            Turn::Zero => u,
            Turn::MinusQuarter => [u[0], -u[2], u[1]],
            Turn::PlusQuarter => [u[0], u[2], -u[1]],
            Turn::General(m) => add(scale(u[0], m[0]), add(scale(u[1], m[1]), scale(u[2], m[2]))),
        }
    }

    /// `E · I · Eᵀ` for a symmetric `I`.
    #[inline(always)]
    fn rotate_sym(self, i: Sym3) -> Sym3 {
        match self {
            Turn::Zero => i,
            // Rows/columns (0, 1, 2) of the result are (0, 2, −1) of `i`.
            Turn::MinusQuarter => Sym3 {
                xx: i.xx,
                yy: i.zz,
                zz: i.yy,
                xy: i.xz,
                xz: -i.xy,
                yz: -i.yz,
            },
            // Rows/columns (0, 1, 2) of the result are (0, −2, 1) of `i`.
            Turn::PlusQuarter => Sym3 {
                xx: i.xx,
                yy: i.zz,
                zz: i.yy,
                xy: -i.xz,
                xz: i.xy,
                yz: -i.yz,
            },
            Turn::General(m) => {
                let r = Matrix3::new(
                    m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
                );
                Sym3::from_matrix(&(r * i.to_matrix() * r.transpose()))
            }
        }
    }
}

/// A symmetric 3×3 matrix by its six entries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Sym3 {
    pub xx: f64,
    pub yy: f64,
    pub zz: f64,
    pub xy: f64,
    pub xz: f64,
    pub yz: f64,
}

impl Sym3 {
    /// The upper triangle of `m` (assumed symmetric).
    pub(crate) fn from_matrix(m: &Matrix3<f64>) -> Sym3 {
        Sym3 {
            xx: m[(0, 0)],
            yy: m[(1, 1)],
            zz: m[(2, 2)],
            xy: m[(0, 1)],
            xz: m[(0, 2)],
            yz: m[(1, 2)],
        }
    }

    /// The full matrix.
    pub(crate) fn to_matrix(self) -> Matrix3<f64> {
        Matrix3::new(
            self.xx, self.xy, self.xz, self.xy, self.yy, self.yz, self.xz, self.yz, self.zz,
        )
    }

    /// `I · v`.
    #[inline(always)]
    pub(crate) fn mul(&self, v: [f64; 3]) -> [f64; 3] {
        [
            self.xx * v[0] + self.xy * v[1] + self.xz * v[2],
            self.xy * v[0] + self.yy * v[1] + self.yz * v[2],
            self.xz * v[0] + self.yz * v[1] + self.zz * v[2],
        ]
    }

    /// `Rz(q) · I · Rz(q)ᵀ` from `c = cos q`, `s = sin q`.
    #[inline(always)]
    fn rotate_z(self, c: f64, s: f64) -> Sym3 {
        // With the double angle: c² = (1 + c₂)/2, s² = (1 − c₂)/2, cs = s₂/2.
        let c2 = c * c - s * s;
        let s2 = 2.0 * c * s;
        let mean = 0.5 * (self.xx + self.yy);
        let half = 0.5 * (self.xx - self.yy);
        let d = c2 * half - s2 * self.xy;
        Sym3 {
            xx: mean + d,
            yy: mean - d,
            zz: self.zz,
            xy: s2 * half + c2 * self.xy,
            xz: c * self.xz - s * self.yz,
            yz: s * self.xz + c * self.yz,
        }
    }
}

/// `a × b`.
#[inline(always)]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `a + b`.
#[inline(always)]
pub(crate) fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a − b`.
#[inline(always)]
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a · b`.
#[inline(always)]
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `k · a`.
#[inline(always)]
pub(crate) fn scale(k: f64, a: [f64; 3]) -> [f64; 3] {
    [k * a[0], k * a[1], k * a[2]]
}

/// The mass properties of a body about a frame's origin: mass `m`, first
/// moment `h = m·c` (c the centre of mass) and the rotational inertia `i`
/// about the origin (not the centre of mass). These ten numbers are the
/// spatial inertia `[i, [h]×; [h]×ᵀ, m·1]` without its zeros and repeats.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BodyInertia {
    pub m: f64,
    pub h: [f64; 3],
    pub i: Sym3,
}

impl BodyInertia {
    /// From mass, centre of mass and inertia about the centre of mass
    /// (parallel-axis theorem).
    pub(crate) fn new(mass: f64, com: &Vector3<f64>, inertia_com: &Matrix3<f64>) -> BodyInertia {
        let c = [com.x, com.y, com.z];
        let mut i = Sym3::from_matrix(inertia_com);
        // i_o = i_c + m (|c|² 1 − c cᵀ).
        i.xx += mass * (c[1] * c[1] + c[2] * c[2]);
        i.yy += mass * (c[0] * c[0] + c[2] * c[2]);
        i.zz += mass * (c[0] * c[0] + c[1] * c[1]);
        i.xy -= mass * c[0] * c[1];
        i.xz -= mass * c[0] * c[2];
        i.yz -= mass * c[1] * c[2];
        BodyInertia {
            m: mass,
            h: scale(mass, c),
            i,
        }
    }

    /// `self + other`, both about the same origin in the same axes.
    #[inline(always)]
    pub(crate) fn add(&mut self, o: &BodyInertia) {
        self.m += o.m;
        self.h = add(self.h, o.h);
        self.i.xx += o.i.xx;
        self.i.yy += o.i.yy;
        self.i.zz += o.i.zz;
        self.i.xy += o.i.xy;
        self.i.xz += o.i.xz;
        self.i.yz += o.i.yz;
    }
}

/// A joint's frame in its parent's at angle `q`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct JointFrame<'a> {
    /// cos q.
    pub c: f64,
    /// sin q.
    pub s: f64,
    /// The fixed part.
    pub shape: &'a JointShape,
}

impl<'a> JointFrame<'a> {
    /// The frame of `shape` at angle `q`.
    #[inline(always)]
    pub(crate) fn new(shape: &'a JointShape, q: f64) -> JointFrame<'a> {
        let (s, c) = sin_cos(q);
        JointFrame { c, s, shape }
    }

    /// `Rz(q) · v`.
    #[inline(always)]
    fn rz(&self, v: [f64; 3]) -> [f64; 3] {
        [self.c * v[0] - self.s * v[1], self.s * v[0] + self.c * v[1], v[2]]
    }

    /// `Rz(q)ᵀ · v`.
    #[inline(always)]
    fn rz_t(&self, v: [f64; 3]) -> [f64; 3] {
        [self.c * v[0] + self.s * v[1], -self.s * v[0] + self.c * v[1], v[2]]
    }

    /// A vector in child coordinates, turned into parent axes: `R · v`.
    #[inline(always)]
    pub(crate) fn parent_axes(&self, v: [f64; 3]) -> [f64; 3] {
        self.shape.turn.rotate(self.rz(v))
    }

    /// A vector in parent coordinates, turned into child axes: `Rᵀ · v`.
    #[inline(always)]
    pub(crate) fn child_axes(&self, v: [f64; 3]) -> [f64; 3] {
        self.rz_t(self.shape.turn.unrotate(v))
    }

    /// `p × v`, skipping the coordinate of `p` its turn says is zero.
    #[inline(always)]
    pub(crate) fn p_cross(&self, v: [f64; 3]) -> [f64; 3] {
        let p = self.shape.p;
        match self.shape.turn {
            // p = (a, 0, d).
            Turn::Zero => [-p[2] * v[1], p[2] * v[0] - p[0] * v[2], p[0] * v[1]],
            // p = (a, ±d, 0).
            Turn::MinusQuarter | Turn::PlusQuarter => [p[1] * v[2], -p[0] * v[2], p[0] * v[1] - p[1] * v[0]],
            Turn::General(..) => cross(p, v),
        }
    }

    /// A spatial force `(n, f)` (moment about the child origin, force) in
    /// child coordinates, expressed in the parent: `(R n + p × R f, R f)`.
    #[inline(always)]
    pub(crate) fn force_to_parent(&self, n: [f64; 3], f: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let f = self.parent_axes(f);
        (add(self.parent_axes(n), self.p_cross(f)), f)
    }

    /// The moment about the parent origin (`z` component only) of the
    /// spatial force `(n, f)` in child coordinates: the last step of a CRBA
    /// column, where only the joint axis component is wanted.
    #[inline(always)]
    pub(crate) fn force_to_parent_z(&self, n: [f64; 3], f: [f64; 3]) -> f64 {
        let (n, _) = self.force_to_parent(n, f);
        n[2]
    }

    /// The child → parent rotation as a matrix.
    #[cfg(test)]
    pub(crate) fn rotation(&self) -> Matrix3<f64> {
        let x = self.parent_axes([1.0, 0.0, 0.0]);
        let y = self.parent_axes([0.0, 1.0, 0.0]);
        let z = self.parent_axes([0.0, 0.0, 1.0]);
        Matrix3::new(x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2])
    }

    /// The child frame's axes in the base from the parent's:
    /// `R_parent · R`, both as columns.
    #[inline(always)]
    pub(crate) fn compose(&self, r: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
        // R_parent · E: for Rx(±π/2) a signed swap of columns 1 and 2.
        let (x, y, z) = match self.shape.turn {
            Turn::Zero => (r[0], r[1], r[2]),
            Turn::MinusQuarter => (r[0], scale(-1.0, r[2]), r[1]),
            Turn::PlusQuarter => (r[0], r[2], scale(-1.0, r[1])),
            // Column j of R·E is Σₖ E[k][j] rₖ.
            Turn::General(e) => {
                let col = |j: usize| add(scale(e[0][j], r[0]), add(scale(e[1][j], r[1]), scale(e[2][j], r[2])));
                (col(0), col(1), col(2))
            }
        };
        // · Rz(q).
        let (c, s) = (self.c, self.s);
        [add(scale(c, x), scale(s, y)), add(scale(-s, x), scale(c, y)), z]
    }

    /// A body's inertia about the child origin in child axes, expressed
    /// about the parent origin in parent axes:
    /// `i' = R i Rᵀ + 2 (p·h') 1 − (h' pᵀ + p h'ᵀ) + m (|p|² 1 − p pᵀ)`
    /// with `h' = R h` (then `h'` becomes `R h + m p`).
    #[inline(always)]
    pub(crate) fn inertia_to_parent(&self, b: &BodyInertia) -> BodyInertia {
        let i = self.shape.turn.rotate_sym(b.i.rotate_z(self.c, self.s));
        let h = self.parent_axes(b.h);
        let p = self.shape.p;
        let m = b.m;
        let ph = dot(p, h);
        let pp = dot(p, p);
        let mp = scale(m, p);
        let i = Sym3 {
            xx: i.xx + 2.0 * ph - 2.0 * h[0] * p[0] + m * pp - mp[0] * p[0],
            yy: i.yy + 2.0 * ph - 2.0 * h[1] * p[1] + m * pp - mp[1] * p[1],
            zz: i.zz + 2.0 * ph - 2.0 * h[2] * p[2] + m * pp - mp[2] * p[2],
            xy: i.xy - h[0] * p[1] - p[0] * h[1] - mp[0] * p[1],
            xz: i.xz - h[0] * p[2] - p[0] * h[2] - mp[0] * p[2],
            yz: i.yz - h[1] * p[2] - p[1] * h[2] - mp[1] * p[2],
        };
        BodyInertia { m, h: add(h, mp), i }
    }
}

/// `(sin x, cos x)`, both from one argument reduction.
///
/// For |x| < 2²⁰ (every joint angle): x = n·π/2 + r with |r| ≤ π/4 by
/// Cody–Waite reduction (π/2 split as fdlibm's `pio2_1 + pio2_1t`, the first
/// 33 bits exact so `n·pio2_1` has no rounding), then fdlibm's minimax
/// kernels `__kernel_sin` and `__kernel_cos` (Sun Microsystems' fdlibm 5.3,
/// k_sin.c and k_cos.c, the coefficients S1–S6 and C1–C6 below), about
/// 1 ulp. Larger or non-finite arguments go to the standard library.
#[inline(always)]
// fdlibm's constants as it prints them, digits beyond a double's included.
#[allow(clippy::excessive_precision)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // fdlibm e_rem_pio2.c (its invpio2 is the double nearest 2/π).
    const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
    const PIO2_1: f64 = 1.570_796_326_734_125_614_17e+00;
    const PIO2_1T: f64 = 6.077_100_506_506_192_249_32e-11;
    // fdlibm k_sin.c.
    const S1: f64 = -1.666_666_666_666_663_243_48e-01;
    const S2: f64 = 8.333_333_333_322_489_461_24e-03;
    const S3: f64 = -1.984_126_982_985_794_931_34e-04;
    const S4: f64 = 2.755_731_370_707_006_767_89e-06;
    const S5: f64 = -2.505_076_025_340_686_341_95e-08;
    const S6: f64 = 1.589_690_995_211_550_102_21e-10;
    // fdlibm k_cos.c.
    const C1: f64 = 4.166_666_666_666_660_190_37e-02;
    const C2: f64 = -1.388_888_888_887_410_957_49e-03;
    const C3: f64 = 2.480_158_728_947_672_941_78e-05;
    const C4: f64 = -2.755_731_435_139_066_330_35e-07;
    const C5: f64 = 2.087_572_321_298_174_827_90e-09;
    const C6: f64 = -1.135_964_755_778_819_482_65e-11;

    // NaN and ±∞ fail the test too.
    if x.is_nan() || x.abs() >= 1_048_576.0 {
        return x.sin_cos();
    }
    // Round to nearest by the 1.5·2⁵² trick (|x·2/π| < 2⁵¹), which keeps
    // the reduction free of a libm call.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let n = (x * INV_PIO2 + ROUND) - ROUND;
    let r = (x - n * PIO2_1) - n * PIO2_1T;
    let z = r * r;
    let sin_r = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let poly = z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    let cos_r = w + (((1.0 - w) - hz) + poly);
    match (n as i64) & 3 {
        0 => (sin_r, cos_r),
        1 => (cos_r, -sin_r),
        2 => (-sin_r, -cos_r),
        _ => (-cos_r, sin_r),
    }
}

/// Runs `$body` once for each listed joint index, written out: each joint
/// gets its own copy of the code, so each of its matches on the joint's
/// turn is a branch of its own that the processor predicts every time.
macro_rules! each_joint {
    ($i:ident in [$($n:literal)*] $body:block) => {
        $( { let $i: usize = $n; $body } )*
    };
}
pub(crate) use each_joint;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::spatial::{rot_x, rot_z, rpy, spatial_inertia};

    #[test]
    fn sin_cos_matches_the_standard_library() {
        let mut worst: f64 = 0.0;
        let mut x = -40.0;
        while x < 40.0 {
            let (s, c) = sin_cos(x);
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
            x += 0.000_731;
        }
        assert!(worst < 4e-16, "worst {worst:e}");
        for x in [0.0, -0.0, std::f64::consts::FRAC_PI_4, 1e7, -3e9] {
            let (s, c) = sin_cos(x);
            assert!((s - x.sin()).abs() < 4e-16 && (c - x.cos()).abs() < 4e-16, "{x}");
        }
        assert!(sin_cos(f64::NAN).0.is_nan() && sin_cos(f64::INFINITY).1.is_nan());
    }

    #[test]
    fn frame_operations_match_the_matrices() {
        // The three kinds of a Franka arm's joints, then two general ones.
        let cases = [
            (rot_x(0.0), Vector3::new(0.0, 0.0, 0.333)),
            (rot_x(-std::f64::consts::FRAC_PI_2), Vector3::new(-0.0825, 0.384, 0.0)),
            (rot_x(std::f64::consts::FRAC_PI_2), Vector3::new(0.0, -0.316, 0.0)),
            (rot_x(0.7), Vector3::new(0.1, -0.2 * 0.7f64.sin(), 0.2 * 0.7f64.cos())),
            (rpy(&[0.3, -1.1, 2.0]), Vector3::new(0.05, 0.1, -0.2)),
        ];
        let kinds: Vec<_> = cases.iter().map(|(r, o)| JointShape::new(r, o).turn).collect();
        assert!(matches!(
            kinds[..],
            [
                Turn::Zero,
                Turn::MinusQuarter,
                Turn::PlusQuarter,
                Turn::General(_),
                Turn::General(_)
            ]
        ));
        let inertia = spatial_inertia(
            1.3,
            &Vector3::new(0.1, -0.2, 0.05),
            &Matrix3::new(0.02, 0.001, -0.002, 0.001, 0.03, 0.004, -0.002, 0.004, 0.01),
        );
        let body = BodyInertia::new(
            1.3,
            &Vector3::new(0.1, -0.2, 0.05),
            &Matrix3::new(0.02, 0.001, -0.002, 0.001, 0.03, 0.004, -0.002, 0.004, 0.01),
        );
        for (fixed, origin) in cases {
            let shape = JointShape::new(&fixed, &origin);
            for q in [0.0, 0.4, -2.1] {
                let f = JointFrame::new(&shape, q);
                let r = fixed * rot_z(q);
                assert!((f.rotation() - r).abs().max() < 1e-15);
                for k in 0..3 {
                    assert!((f.shape.p[k] - origin[k]).abs() < 1e-15);
                }
                let v = Vector3::new(0.3, -0.7, 1.1);
                let up = f.parent_axes([v.x, v.y, v.z]);
                let down = f.child_axes([v.x, v.y, v.z]);
                assert!((Vector3::from(up) - r * v).abs().max() < 1e-15);
                assert!((Vector3::from(down) - r.transpose() * v).abs().max() < 1e-15);
                // Against the 6×6 congruence X*ᵀ I X of the spatial inertia.
                let pose = crate::model::spatial::Pose { rotation: r, origin };
                let x = pose.motion_to_child();
                let expected = x.transpose() * inertia * x;
                let got = f.inertia_to_parent(&body);
                let got6 = spatial_inertia(
                    got.m,
                    &(Vector3::from(got.h) / got.m),
                    &(got.i.to_matrix()
                        - BodyInertia::new(got.m, &(Vector3::from(got.h) / got.m), &Matrix3::zeros())
                            .i
                            .to_matrix()),
                );
                assert!((got6 - expected).abs().max() < 1e-13, "{shape:?} {q}");
            }
        }
    }
}
