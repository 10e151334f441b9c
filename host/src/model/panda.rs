//! Franka Emika Panda parameters.
//!
//! Kinematics: Franka's published modified Denavit–Hartenberg table (Franka
//! Control Interface documentation, "Robot and interface specifications"):
//! each joint frame is `Rx(α) · Tx(a) · Rz(q) · Tz(d)` from the previous
//! one, then the flange 0.107 m along the last z axis and the Franka Hand's
//! TCP 0.1034 m further, turned −45° about z.
//!
//! Limits: the same page (position, velocity, 87 N·m for joints 1–4 and
//! 12 N·m for 5–7, 1000 N·m/s torque rate).
//!
//! Inertia: franka_description's identified values (Gaz, Cognetti, Oliva,
//! Robuffo Giordano, De Luca, "Dynamic Identification of the Franka Emika
//! Panda Robot With Retrieval of Feasible Parameters Using Penalty-Based
//! Optimization", IEEE RA-L 2019), as shipped in example-robot-data 6.0's
//! panda.urdf; the hand (0.73 kg) and both fingers (0.015 kg each, closed)
//! are lumped into link 7. `tests/model.rs` checks each link's inertia is
//! physically valid (positive definite, triangle inequalities).

use nalgebra::{Matrix3, Vector3};

/// One row of the modified DH table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DhRow {
    /// Link length a (m), along the previous x.
    pub a: f64,
    /// Link offset d (m), along the new z.
    pub d: f64,
    /// Twist α (rad), about the previous x.
    pub alpha: f64,
}

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;

/// Joints 1..7.
pub const DH: [DhRow; 7] = [
    DhRow {
        a: 0.0,
        d: 0.333,
        alpha: 0.0,
    },
    DhRow {
        a: 0.0,
        d: 0.0,
        alpha: -HALF_PI,
    },
    DhRow {
        a: 0.0,
        d: 0.316,
        alpha: HALF_PI,
    },
    DhRow {
        a: 0.0825,
        d: 0.0,
        alpha: HALF_PI,
    },
    DhRow {
        a: -0.0825,
        d: 0.384,
        alpha: -HALF_PI,
    },
    DhRow {
        a: 0.0,
        d: 0.0,
        alpha: HALF_PI,
    },
    DhRow {
        a: 0.088,
        d: 0.0,
        alpha: HALF_PI,
    },
];

/// Flange along link 7's z (m).
pub const FLANGE_D: f64 = 0.107;
/// Franka Hand TCP beyond the flange, along z (m).
pub const HAND_TCP_D: f64 = 0.1034;
/// The hand is mounted turned −45° about z.
pub const HAND_YAW: f64 = -std::f64::consts::FRAC_PI_4;

/// Joint position limits (rad).
pub const Q_MIN: [f64; 7] = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973];
/// Joint position limits (rad).
pub const Q_MAX: [f64; 7] = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
/// Joint velocity limits (rad/s).
pub const QD_MAX: [f64; 7] = [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100];
/// Joint torque limits (N·m).
pub const TAU_MAX: [f64; 7] = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];
/// Torque rate limit (N·m/s).
pub const TAU_RATE_MAX: f64 = 1000.0;

/// Franka's "ready" pose: (0, −π/4, 0, −3π/4, 0, π/2, π/4).
pub const Q_READY: [f64; 7] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

/// Mass, centre of mass and inertia about the centre of mass, in the link
/// frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertial {
    /// kg.
    pub mass: f64,
    /// m, link frame.
    pub com: Vector3<f64>,
    /// kg·m² about the centre of mass, link frame axes.
    pub inertia: Matrix3<f64>,
}

fn sym(ixx: f64, ixy: f64, ixz: f64, iyy: f64, iyz: f64, izz: f64) -> Matrix3<f64> {
    Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz)
}

fn link(mass: f64, com: [f64; 3], i: [f64; 6]) -> Inertial {
    Inertial {
        mass,
        com: Vector3::from(com),
        inertia: sym(i[0], i[1], i[2], i[3], i[4], i[5]),
    }
}

/// Combines rigid bodies expressed in one frame (parallel-axis theorem).
pub fn combine(parts: &[Inertial]) -> Inertial {
    let mass: f64 = parts.iter().map(|p| p.mass).sum();
    let com = parts.iter().map(|p| p.com * p.mass).sum::<Vector3<f64>>() / mass;
    let mut inertia = Matrix3::zeros();
    for p in parts {
        let r = p.com - com;
        inertia += p.inertia + p.mass * (Matrix3::identity() * r.dot(&r) - r * r.transpose());
    }
    Inertial { mass, com, inertia }
}

/// Links 1..7, the hand lumped into 7.
pub fn inertials() -> [Inertial; 7] {
    let link7 = link(
        0.735522,
        [1.0517e-02, -4.252e-03, 6.1597e-02],
        [0.012516, -0.000428, -0.001196, 0.010027, -0.000741, 0.004815],
    );
    // The hand frame is the flange (0.107 along z) turned −45° about z.
    let (s, c) = HAND_YAW.sin_cos();
    let r_hand = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    let in_link7 = |b: Inertial| Inertial {
        mass: b.mass,
        com: r_hand * b.com + Vector3::new(0.0, 0.0, FLANGE_D),
        inertia: r_hand * b.inertia * r_hand.transpose(),
    };
    let hand = in_link7(link(0.73, [-0.01, 0.0, 0.03], [0.001, 0.0, 0.0, 0.0025, 0.0, 0.0017]));
    let finger = |y: f64| {
        in_link7(link(
            0.015,
            [0.0, y * 0.0, 0.0584],
            [2.375e-06, 0.0, 0.0, 2.375e-06, 0.0, 7.5e-07],
        ))
    };
    [
        link(
            4.970684,
            [0.003875, 0.002081, -0.04762],
            [0.70337, -0.000139, 0.006772, 0.70661, 0.019169, 0.009117],
        ),
        link(
            0.646926,
            [-0.003141, -0.02872, 0.003495],
            [0.007962, -0.003925, 0.010254, 0.02811, 0.000704, 0.025995],
        ),
        link(
            3.228604,
            [2.7518e-02, 3.9252e-02, -6.6502e-02],
            [0.037242, -0.004761, -0.011396, 0.036155, -0.012805, 0.01083],
        ),
        link(
            3.587895,
            [-5.317e-02, 1.04419e-01, 2.7454e-02],
            [0.025853, 0.007796, -0.001332, 0.019552, 0.008641, 0.028323],
        ),
        link(
            1.225946,
            [-1.1953e-02, 4.1065e-02, -3.8437e-02],
            [0.035549, -0.002117, -0.004037, 0.029474, 0.000229, 0.008627],
        ),
        link(
            1.666555,
            [6.0149e-02, -1.4117e-02, -1.0517e-02],
            [0.001964, 0.000109, -0.001158, 0.004354, 0.000341, 0.005433],
        ),
        combine(&[link7, hand, finger(1.0), finger(-1.0)]),
    ]
}
