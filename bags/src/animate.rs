//! `acrobot bag animate`: a GIF of a recorded run, each frame labelled with the hybrid mode
//! in force (the last `HybridStatus` at or before the frame's time) when the bag has one.

use std::path::Path;

use crate::error::{BagError, BagResult};
use crate::reader::{require_states, RunSeries};

/// A GIF of one run (`acrobot bag animate`), labelled with the hybrid mode when recorded.
pub fn animate(run: &RunSeries, gif: &Path) -> BagResult<()> {
    require_states(run)?;
    let mut opts = acrobot_viz::AnimOptions { title: run.label.clone(), ..Default::default() };
    if !run.hybrid.is_empty() {
        // Mode in force at each joint-state time (last status at or before t).
        let mut j = 0;
        let labels = run
            .t
            .iter()
            .map(|&t| {
                while j + 1 < run.hybrid.len() && run.hybrid[j + 1].t <= t {
                    j += 1;
                }
                run.hybrid[j].mode.clone()
            })
            .collect();
        opts.labels = Some(labels);
    }
    acrobot_viz::animate_acrobot(gif, &run.params, &run.t, &run.x, &opts).map_err(|e| BagError::Figure(e.to_string()))
}
