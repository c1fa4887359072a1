//! Simulation time ↔ `builtin_interfaces/Time` stamps, and the lockstep time
//! recovery.
//!
//! A stamp holds t as (sec, nanosec) with nanosec = round((t − ⌊t⌋)·10⁹), so it
//! is exact to 0.5 ns but not to the last bit of the f64 t. In lockstep the
//! simulator publishes state k at t_k = k·period (computed, not accumulated, as
//! `simulate_sampled` does); a controller node recovers **exactly** that f64 as
//! k = round(stamp / period), t = k·period — so every controller sees the same
//! t as in-process, bit for bit. Stamps are compared as integers (sec, nanosec).

use acrobot_msgs::Time;

/// The stamp of t (non-finite or out-of-range t → zero, never a panic).
pub fn stamp(t: f64) -> Time {
    Time::from_secs_f64(t).unwrap_or(Time::ZERO)
}

/// Step index of a stamp on the grid t_k = k·period (None when off the grid by more than 1 µs).
pub fn step_index(s: &Time, period: f64) -> Option<u64> {
    if !(period.is_finite() && period > 0.0) || s.nanosec >= 1_000_000_000 {
        return None;
    }
    let t = s.as_secs_f64();
    if t < 0.0 {
        return None;
    }
    let k = (t / period).round();
    if (k * period - t).abs() > 1e-6 {
        return None;
    }
    Some(k as u64)
}

/// The in-process t_k of a lockstep stamp.
pub fn lockstep_time(s: &Time, period: f64) -> Option<f64> {
    step_index(s, period).map(|k| k as f64 * period)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_times_round_trip_exactly() {
        let period = 0.02;
        for k in [0u64, 1, 3, 7, 749, 750, 123_456] {
            let t = k as f64 * period;
            let s = stamp(t);
            assert_eq!(step_index(&s, period), Some(k));
            assert_eq!(lockstep_time(&s, period).unwrap().to_bits(), t.to_bits());
        }
        assert_eq!(stamp(1.5), Time { sec: 1, nanosec: 500_000_000 });
        assert_eq!(stamp(f64::NAN), Time::ZERO);
        assert_eq!(step_index(&Time { sec: 0, nanosec: 10_000_000 }, 0.02), None);
        assert_eq!(step_index(&Time::ZERO, 0.0), None);
        assert_eq!(step_index(&Time { sec: 0, nanosec: 2_000_000_000 }, 0.02), None);
    }
}
