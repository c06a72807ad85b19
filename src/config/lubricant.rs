//! `[lubricant]`: its physical scalars (`PARAMS`), and which films act.

use super::{Config, Key, read::*};
use crate::model::Films;

pub(super) static KEYS: &[Key<Config>] = keys![Config;
    films: |at, v, cfg| {
        cfg.opt.films = pick(at, v, &[("drive", Films::Drive), ("both", Films::Both)])?
    };
    film_in_contact: |at, v, cfg| cfg.opt.film_in_contact = boolean(at, v)?;
];
