// The DTE rate's RMS and largest magnitude: twin of
// src/observe/plugins/rate.rs.

fn rate_reset() -> array<real, RATE_STATE> {
    return array<real, RATE_STATE>(0.0, 0.0);
}

fn rate_add(s: array<real, RATE_STATE>, x: Seen) -> array<real, RATE_STATE> {
    return array<real, RATE_STATE>(s[0] + x.v * x.v, max(s[1], abs(x.v)));
}

fn rate_finish(s: array<real, RATE_STATE>, n: u32) -> array<real, RATE_COLUMNS> {
    return array<real, RATE_COLUMNS>(sqrt(s[0] / real(n)), s[1]);
}
