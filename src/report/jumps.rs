//! Jump and overlap detection on pairs of up/down sweep branches.
//! (Stub: filled in by the sweep work; see issue 4.)

use crate::engine::Row;
use crate::schedule::Lane;
use anyhow::Result;

/// Summary of one lane pair (same non-speed axes, up and down branches).
#[derive(Clone, Debug, Default)]
pub struct JumpSummary {
    /// index of the up lane and the down lane in the lane list
    pub up: Option<usize>,
    pub down: Option<usize>,
}

pub fn summarize(_lanes: &[Lane], _rows: &[Vec<Row>], _overlap_tolerance: f64) -> Vec<JumpSummary> {
    vec![]
}

pub fn render(_s: &[JumpSummary], _extra: &[&str]) -> Result<Vec<u8>> {
    Ok(vec![])
}
