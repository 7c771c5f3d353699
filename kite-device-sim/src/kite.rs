//! What the simulated ground station is attached to: the steering motor, the kite (the
//! kite_plant FMU's model core) and the line-angle encoders.
//!
//! The motor position follows the device's applied `u` through a first-order lag; the
//! kite's input `u` is the motor position (its mean over each tick, the exact integral of
//! the lag, so sampling adds no half tick of delay), acting after the kite's own delay.
//! The encoders read `angle_1 = sign_1 θ_m + offset_1`, `angle_2 = sign_2 φ_m + offset_2`
//! from the plant's measured angles (exact unless the disturbances add sensor noise), so
//! the host computes `θ = (angle_1 - offset_1) · sign_1` and likewise φ.

use kite_core::model::{DomainExit, KiteParams, KiteState};
use kite_core::plant::{Advance, Disturbances, Plant};

/// The engaged start of `harness/systems/closed_loop.ssd`: the crossing of the built-in
/// figure-of-eight, heading along the path.
pub const ENGAGED_START: KiteState = KiteState {
    theta: 0.5,
    phi: 0.0,
    psi: 2.2843006557352,
};

/// Longest RK4 sub-step of the kite \[s\] (the kite_plant FMU's default: 0.03 s / 10).
const MAX_SUBSTEP: f64 = 0.003;

/// The simulated kite's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KiteOptions {
    /// Eq. 1-2's parameters (the kite_plant FMU's defaults: L 25 m, E 5, g 1.2 /m, w 7 m/s).
    pub params: KiteParams,
    /// The kite's own input delay \[s\] (0.16: with the motor's lag (0.01 s), the wait for the
    /// device's next tick and the state frame's age (about 5 ms each on average at 100 Hz)
    /// the loop's delay is near the controller's default `tau_hat` = 0.18 s).
    pub tau: f64,
    /// Where each session's kite starts (parked until the first armed command).
    pub start: KiteState,
    /// Wind and sensor imperfections (default none), reproducible from their seed.
    pub disturbances: Disturbances,
}

impl Default for KiteOptions {
    fn default() -> Self {
        let params = KiteParams::PAPER;
        KiteOptions {
            params,
            tau: 0.16,
            start: ENGAGED_START,
            disturbances: Disturbances::none(params.w),
        }
    }
}

impl KiteOptions {
    /// Checks the settings (the kite_plant FMU's ranges).
    pub fn validate(&self) -> Result<(), String> {
        let p = &self.params;
        let s = &self.start;
        let checks = [
            ((1.0..=2000.0).contains(&p.l), "L in [1, 2000] m"),
            ((0.5..=50.0).contains(&p.e), "E in [0.5, 50]"),
            ((0.001..=100.0).contains(&p.g), "g in [0.001, 100] 1/m"),
            ((0.0..=50.0).contains(&p.w), "w in [0, 50] m/s"),
            ((0.0..=5.0).contains(&self.tau), "kite tau in [0, 5] s"),
            (
                (0.01..=1.56).contains(&s.theta),
                "theta0 in [0.01, 1.56] rad",
            ),
            ((-1.5..=1.5).contains(&s.phi), "phi0 in [-1.5, 1.5] rad"),
            (s.psi.is_finite(), "psi0 finite"),
            (
                (0.0..=1.0).contains(&self.disturbances.wind.turbulence_intensity),
                "turbulence intensity in [0, 1]",
            ),
            (
                (0.0..=1.0).contains(&self.disturbances.sensors.noise_std),
                "encoder noise in [0, 1] rad",
            ),
        ];
        match checks.iter().find(|(ok, _)| !ok) {
            Some((_, what)) => Err(format!("kite: {what}")),
            None => Ok(()),
        }
    }
}

/// The encoders' mounting: signs and zero offsets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Encoders {
    /// Sign of `angle_1` against θ (+1 or -1).
    pub sign_1: f64,
    /// `angle_1` at θ = 0 \[rad\].
    pub offset_1: f64,
    /// Sign of `angle_2` against φ (+1 or -1).
    pub sign_2: f64,
    /// `angle_2` at φ = 0 \[rad\].
    pub offset_2: f64,
}

impl Default for Encoders {
    fn default() -> Self {
        Encoders {
            sign_1: 1.0,
            offset_1: 0.0,
            sign_2: 1.0,
            offset_2: 0.0,
        }
    }
}

impl Encoders {
    /// Checks signs and offsets.
    pub fn validate(&self) -> Result<(), String> {
        for (sign, offset, n) in [
            (self.sign_1, self.offset_1, 1),
            (self.sign_2, self.offset_2, 2),
        ] {
            if sign.abs() != 1.0 {
                return Err(format!("encoder {n}: sign {sign} is not +1 or -1"));
            }
            if !offset.is_finite() {
                return Err(format!("encoder {n}: offset {offset} is not finite"));
            }
        }
        Ok(())
    }

    /// The raw angles of `(θ, φ)`.
    pub fn read(&self, theta: f64, phi: f64) -> (f64, f64) {
        (
            self.sign_1 * theta + self.offset_1,
            self.sign_2 * phi + self.offset_2,
        )
    }
}

/// The steering motor: a first-order lag from the applied `u` to its position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motor {
    /// Time constant \[s\]; 0: the position is the applied `u`.
    pub lag: f64,
    /// Position [-1, 1].
    pub position: f64,
}

impl Motor {
    /// Holds `u` for `h` seconds; returns the mean position over them.
    pub fn advance(&mut self, u: f64, h: f64) -> f64 {
        if h <= 0.0 {
            return self.position;
        }
        if self.lag <= 0.0 {
            self.position = u;
            return u;
        }
        let decay = (-h / self.lag).exp();
        let start = self.position - u;
        self.position = u + start * decay;
        u + start * self.lag / h * (1.0 - decay)
    }
}

/// How the kite fares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Flight {
    /// At its start, waiting for the session's first armed command.
    Parked,
    /// Flying.
    Flying,
    /// It touched the ground or left the domain, and stays there.
    Crashed,
}

/// The kite of one session.
#[derive(Clone, Debug)]
pub struct Kite {
    options: KiteOptions,
    plant: Plant,
    /// How it fares.
    pub flight: Flight,
}

/// What [`Kite::advance`] has to report.
#[derive(Clone, Debug, PartialEq)]
pub enum KiteEvent {
    /// Nothing new.
    None,
    /// The kite crashed: the plant's crash report.
    Crashed(String),
}

impl Kite {
    /// A kite parked at its start, whose steering was at `u` so far.
    pub fn parked(options: KiteOptions, u: f64) -> Self {
        let plant = Plant::with_disturbances(
            options.params,
            options.tau,
            1,
            options.start,
            0.0,
            u,
            &options.disturbances,
        );
        Kite {
            options,
            plant,
            flight: Flight::Parked,
        }
    }

    /// Lets a parked kite fly from its start, its steering at `u` until now.
    pub fn release(&mut self, u: f64) {
        if self.flight == Flight::Parked {
            *self = Kite::parked(self.options, u);
            self.flight = Flight::Flying;
        }
    }

    /// Flies `h` seconds with the steering input `u` held (a parked or crashed kite stays).
    pub fn advance(&mut self, h: f64, u: f64) -> KiteEvent {
        if self.flight != Flight::Flying || h <= 0.0 {
            return KiteEvent::None;
        }
        self.plant.substeps = ((h / MAX_SUBSTEP).ceil() as u32).max(1);
        match self.plant.advance(self.plant.time, h, u) {
            Advance::Flying => KiteEvent::None,
            Advance::Crashed { time, exit } => {
                self.flight = Flight::Crashed;
                KiteEvent::Crashed(self.crash_report(exit, time))
            }
        }
    }

    fn crash_report(&self, exit: DomainExit, time: f64) -> String {
        self.plant.outputs().crash_report(exit, time)
    }

    /// True θ, φ and ψ (wrapped) \[rad\].
    pub fn true_angles(&self) -> (f64, f64, f64) {
        let o = self.plant.outputs();
        (o.theta, o.phi, o.psi)
    }

    /// The measured θ, φ (what the encoders see) \[rad\].
    pub fn measured(&self) -> (f64, f64) {
        let o = self.plant.outputs();
        (o.theta_m, o.phi_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_motor_is_an_exact_first_order_lag() {
        let mut m = Motor {
            lag: 0.02,
            position: 0.0,
        };
        let mut integral = 0.0;
        for k in 1..=10 {
            integral += 0.01 * m.advance(0.5, 0.01);
            let t = f64::from(k) * 0.01;
            assert!((m.position - 0.5 * (1.0 - (-t / 0.02).exp())).abs() < 1e-12);
        }
        // ∫ 0.5 (1 - e^(-t/T)) dt over 0.1 s = 0.5 (0.1 - T (1 - e^(-5))).
        let exact = 0.5 * (0.1 - 0.02 * (1.0 - (-5f64).exp()));
        assert!((integral - exact).abs() < 1e-12, "{integral} vs {exact}");
        let mut instant = Motor {
            lag: 0.0,
            position: 0.2,
        };
        assert_eq!(instant.advance(-0.3, 0.01), -0.3);
        assert_eq!(instant.position, -0.3);
    }

    #[test]
    fn encoders_apply_sign_and_offset() {
        let e = Encoders {
            sign_1: -1.0,
            offset_1: 0.25,
            sign_2: 1.0,
            offset_2: -0.5,
        };
        assert_eq!(e.read(0.5, 0.125), (-0.25, -0.375));
        assert!(e.validate().is_ok());
        assert!(Encoders { sign_2: 0.5, ..e }.validate().is_err());
    }

    #[test]
    fn a_parked_kite_waits_and_a_released_one_flies_the_plant() {
        let options = KiteOptions::default();
        let mut kite = Kite::parked(options, 0.0);
        kite.advance(0.5, 0.0);
        assert_eq!(kite.true_angles().0, 0.5);
        kite.release(0.0);
        let mut reference = Plant::new(options.params, options.tau, 4, options.start, 0.0, 0.0);
        for _ in 0..50 {
            kite.advance(0.01, 0.05);
            reference.advance(reference.time, 0.01, 0.05);
        }
        let (theta, phi, _) = kite.true_angles();
        assert!((theta - reference.state.theta).abs() < 1e-12);
        assert!((phi - reference.state.phi).abs() < 1e-12);
        assert!(theta != 0.5, "it moved");
    }
}
