//! Plotted pictures of a fit: a timeline of foot contacts. The rendered pictures (bodies over
//! the recording's images, the top view) are in [`crate::views`].

use std::path::Path;

use crate::Result;
use crate::plot::{PlotSpec, Series, plot_lines};

/// The timeline of four foot contacts per frame (left heel, right heel, left toe, right toe).
pub fn contact_timeline(path: &Path, contacts: &[[bool; 4]]) -> Result<()> {
    let names = ["left heel", "right heel", "left toe", "right toe"];
    let series: Vec<Series> = (0..4)
        .map(|k| Series {
            name: names[k].into(),
            x: (0..contacts.len()).map(|t| t as f64).collect(),
            y: contacts
                .iter()
                .map(|l| {
                    if l[k] {
                        1.0 + 1.5 * k as f64
                    } else {
                        1.5 * k as f64
                    }
                })
                .collect(),
        })
        .collect();
    plot_lines(
        path,
        &PlotSpec::new(
            "Stage 3: predicted foot contacts (high = contact)",
            "frame",
            "part",
        ),
        &series,
    )?;
    Ok(())
}
