//! `[gear]`: its physical scalars (`PARAMS`), and where the pitch point is.

use super::{Config, Key, read::*};

pub(super) static KEYS: &[Key<Config>] = keys![Config;
    pitch_point: |at, v, cfg| {
        let x = number(at, v)?;
        if !(x.is_finite() && x > 0.0) {
            return Err(at.err(format!("{x} is not allowed: the pitch point s_p must be a positive distance from A along the line of action (m)")));
        }
        cfg.phys.pitch_point = Some(x)
    };
];
