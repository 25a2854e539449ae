//! A kinematic arm: q ← q + q̇·dt within the velocity and position limits, with an optional
//! first-order actuator lag and a feedback delay. The physics of `setik simulate` and of the
//! kinematic loopback node.

use std::collections::VecDeque;

use crate::model::Model;

/// Options of the kinematic model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IntegratorOptions {
    /// Time constant τ of a first-order lag between commanded and actual velocity [s]; 0 = none.
    pub actuator_lag_s: f64,
    /// The measured q lags the actual one by this many steps; 0 = none.
    pub feedback_delay_steps: usize,
}

/// An arm that cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum IntegratorError {
    /// The start configuration has the wrong length or a non-finite entry.
    #[error("{0}")]
    Start(#[from] crate::StepError),
    /// Not one velocity limit per joint.
    #[error("{given} velocity limits for {joints} joints")]
    VelocityLimits {
        /// Given.
        given: usize,
        /// The chain's.
        joints: usize,
    },
    /// A negative or non-finite actuator lag.
    #[error("actuator lag {0} s: must be a finite number ≥ 0")]
    ActuatorLag(f64),
}

/// The kinematic arm.
#[derive(Debug, Clone)]
pub struct Integrator {
    q: Vec<f64>,
    qdot: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    velocity_limit: Vec<f64>,
    options: IntegratorOptions,
    /// Past configurations for the feedback delay (front = oldest).
    history: VecDeque<Vec<f64>>,
}

impl Integrator {
    /// An arm at `q0` with the model's limits (`velocity_limits` overrides the model's).
    ///
    /// # Errors
    /// [`IntegratorError`]: `q0` of the wrong length or not finite, not one velocity limit
    /// per joint, or a bad actuator lag.
    pub fn new(
        model: &Model,
        velocity_limits: &[f64],
        q0: &[f64],
        options: IntegratorOptions,
    ) -> Result<Self, IntegratorError> {
        model.check_q(q0)?;
        if velocity_limits.len() != model.dof() {
            return Err(IntegratorError::VelocityLimits {
                given: velocity_limits.len(),
                joints: model.dof(),
            });
        }
        if !(options.actuator_lag_s.is_finite() && options.actuator_lag_s >= 0.0) {
            return Err(IntegratorError::ActuatorLag(options.actuator_lag_s));
        }
        let mut history = VecDeque::with_capacity(options.feedback_delay_steps + 1);
        for _ in 0..options.feedback_delay_steps {
            history.push_back(q0.to_vec());
        }
        Ok(Self {
            q: q0.to_vec(),
            qdot: vec![0.0; q0.len()],
            lower: model.joints.iter().map(|j| j.lower).collect(),
            upper: model.joints.iter().map(|j| j.upper).collect(),
            velocity_limit: velocity_limits.to_vec(),
            options,
            history,
        })
    }

    /// Advance by `dt` under the velocity command `qdot_cmd` (non-finite entries count as 0).
    pub fn step(&mut self, qdot_cmd: &[f64], dt: f64) {
        if self.options.feedback_delay_steps > 0 {
            // Rotate the oldest buffer to the back, reusing its allocation.
            if let Some(mut old) = self.history.pop_front() {
                old.copy_from_slice(&self.q);
                self.history.push_back(old);
            }
        }
        let alpha = if self.options.actuator_lag_s > 0.0 {
            (dt / self.options.actuator_lag_s).min(1.0)
        } else {
            1.0
        };
        for i in 0..self.q.len() {
            let cmd = qdot_cmd
                .get(i)
                .copied()
                .filter(|v| v.is_finite())
                .unwrap_or(0.0);
            let lim = self.velocity_limit[i];
            let cmd = cmd.clamp(-lim, lim);
            self.qdot[i] += alpha * (cmd - self.qdot[i]);
            let next = self.q[i] + self.qdot[i] * dt;
            let clamped = next.clamp(self.lower[i], self.upper[i]);
            if clamped != next {
                // The joint hit its mechanical stop.
                self.qdot[i] = 0.0;
            }
            self.q[i] = clamped;
        }
    }

    /// The actual configuration.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// The actual joint velocity.
    pub fn qdot(&self) -> &[f64] {
        &self.qdot
    }

    /// What a sensor reports: q delayed by `feedback_delay_steps`.
    pub fn measured(&self) -> &[f64] {
        self.history.front().map_or(&self.q, |v| v.as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        let urdf = r#"<robot name="r"><link name="a"/><link name="b"/>
            <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
            <limit lower="-1" upper="1" velocity="2" effort="1"/></joint></robot>"#;
        Model::from_urdf_str(urdf, "inline", "a", "b").unwrap()
    }

    #[test]
    fn integrates_within_limits() {
        let m = model();
        let mut s = Integrator::new(&m, &[2.0], &[0.0], IntegratorOptions::default()).unwrap();
        s.step(&[1.0], 0.1);
        assert!((s.q()[0] - 0.1).abs() < 1e-12);
        s.step(&[100.0], 0.1); // clamped to 2 rad/s
        assert!((s.q()[0] - 0.3).abs() < 1e-12);
        for _ in 0..10 {
            s.step(&[2.0], 0.1);
        }
        assert_eq!(s.q()[0], 1.0, "stops at the upper limit");
        s.step(&[f64::NAN], 0.1);
        assert_eq!(s.q()[0], 1.0);
    }

    #[test]
    fn lag_and_delay() {
        let m = model();
        let opts = IntegratorOptions {
            actuator_lag_s: 0.1,
            feedback_delay_steps: 2,
        };
        let mut s = Integrator::new(&m, &[2.0], &[0.0], opts).unwrap();
        s.step(&[1.0], 0.01);
        assert!(
            (s.qdot()[0] - 0.1).abs() < 1e-12,
            "first-order lag: 10 % per step"
        );
        assert_eq!(s.measured()[0], 0.0);
        s.step(&[1.0], 0.01);
        assert_eq!(s.measured()[0], 0.0);
        s.step(&[1.0], 0.01);
        assert!(
            s.measured()[0] > 0.0,
            "the measurement follows two steps late"
        );
        assert!(s.measured()[0] < s.q()[0]);
    }
}
