//! Following the simulator's clock: [`SimClockFollower`] is a [`Clock`] that reads `SIM_CLOCK`
//! (`apprentice.sim_clock_t`, published by apprentice-sim on every step) and between ticks
//! extrapolates at the announced speed, never going backwards. Before the first tick it reads
//! the fallback clock (normally [`crate::SystemClock`]; apprentice-sim starts its simulation
//! time at the wall clock by default, so the switch is seamless).

use crate::{Clock, SystemClock};
use apprentice_lcm::{Lcm, LcmError, TypedSubscription};
use apprentice_lcmtypes::apprentice::sim_clock_t;
use apprentice_lcmtypes::channels;
use std::sync::{Arc, Mutex};
use std::time::Duration;

struct State {
    /// (sim utime, wall utime it was received at, speed)
    anchor: Option<(i64, i64, f64)>,
    last: i64,
}

/// A clock that follows `SIM_CLOCK`.
pub struct SimClockFollower {
    sub: TypedSubscription<sim_clock_t>,
    state: Mutex<State>,
    fallback: Arc<dyn Clock>,
}

impl SimClockFollower {
    pub fn new(lcm: &Lcm, fallback: Arc<dyn Clock>) -> Result<SimClockFollower, LcmError> {
        Ok(SimClockFollower {
            sub: lcm.subscribe_on(channels::SIM_CLOCK, 64)?,
            state: Mutex::new(State {
                anchor: None,
                last: i64::MIN,
            }),
            fallback,
        })
    }

    /// The state after the ticks received since the last look.
    fn latest(&self) -> std::sync::MutexGuard<'_, State> {
        let mut st = self.state.lock().unwrap_or_else(|p| p.into_inner());
        while let Ok(m) = self.sub.recv_timeout(Duration::ZERO) {
            st.anchor = Some((m.msg.utime, m.recv_utime, m.msg.speed.max(0.0)));
        }
        st
    }

    /// Whether a tick has been received.
    pub fn following(&self) -> bool {
        self.state
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .anchor
            .is_some()
    }
}

impl Clock for SimClockFollower {
    fn now_utime(&self) -> i64 {
        let mut st = self.latest();
        let t = match st.anchor {
            Some((utime, at, speed)) => {
                let elapsed = (SystemClock.now_utime() - at).max(0) as f64;
                utime + (elapsed * speed).round() as i64
            }
            None => self.fallback.now_utime(),
        };
        // Extrapolation may overshoot the next tick: never go backwards.
        let t = t.max(st.last);
        st.last = t;
        t
    }

    /// The speed the simulator announced (1 before its first tick).
    fn speed(&self) -> f64 {
        self.latest().anchor.map_or(1.0, |a| a.2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ManualClock;

    #[test]
    fn follows_ticks_and_never_goes_back() {
        let lcm = Lcm::new("memq://sim-clock-follower").unwrap();
        let c = SimClockFollower::new(&lcm, Arc::new(ManualClock::new(77))).unwrap();
        assert_eq!(c.now_utime(), 77);
        assert!(!c.following());
        let tick = |utime, speed| sim_clock_t {
            utime,
            wall_utime: 0,
            speed,
            step: 0,
        };
        lcm.publish_on(channels::SIM_CLOCK, &tick(5_000_000, 0.0))
            .unwrap();
        assert_eq!(c.now_utime(), 5_000_000);
        assert!(c.following());
        // speed 0 (paused): stays put
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(c.now_utime(), 5_000_000);
        // a tick back in time (reset of the follower's view) is not followed backwards
        lcm.publish_on(channels::SIM_CLOCK, &tick(4_000_000, 0.0))
            .unwrap();
        assert_eq!(c.now_utime(), 5_000_000);
        // at 10x, 20 ms of wall time is >= 200 ms of sim time
        lcm.publish_on(channels::SIM_CLOCK, &tick(6_000_000, 10.0))
            .unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let t = c.now_utime();
        assert!((6_200_000..6_600_000).contains(&t), "{t}");
        assert_eq!(c.speed(), 10.0);
    }
}
