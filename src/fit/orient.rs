//! Choosing a target's axes where its shape leaves them open: the prototype is laid over
//! the target in each convention the shape cues could not rule out, and the one where it
//! explains the target far better wins. A head cut open at the crown as well as at the
//! neck, or one without its neck (about as tall as it is deep), fits the right way up
//! only so.

use std::path::Path;

use super::overlay::placement_misfit;
use super::{FitError, PreparedPrototype};
use crate::mesh::{
    AxesCandidates, AxesTrial, FoundAxes, HeadFrame, MeshError, TriMesh, every_way, every_way_up,
};

/// How much lower (a share) the best convention's misfit must be than the next one's,
/// or than the cues' own answer's, to be taken. The right way up measured 2–20 times
/// lower than the runner-up (docs/method.md, step 0).
pub const ORIENT_MARGIN: f64 = 0.5;

/// A misfit above which no way tried is taken for right, and every way up is tried: a
/// head the right way up measures 0.16–0.76 (ICT heads, front halves, face scans,
/// `benches/unusual_heads.py`), the wrong way 1.04–3.3.
const POOR_MISFIT: f64 = 1.0;

/// The axes to fit `target` in: the cues' answer where they were sure; otherwise the
/// convention among `candidates` in which the prototype, laid over the target, explains
/// it by far the best (its misfit under [`ORIENT_MARGIN`] times the next one's, or the
/// cues' answer's, which otherwise stands). Every convention tried is in the answer's
/// `trials`.
///
/// # Errors
/// [`MeshError::AxesUnclear`] (as [`FitError::Mesh`]) where the cues refused and no
/// convention fits that much better than the others.
pub fn choose_axes(
    target: &TriMesh,
    proto: &PreparedPrototype,
    candidates: AxesCandidates,
    source: &Path,
) -> Result<FoundAxes, FitError> {
    let AxesCandidates {
        found,
        others,
        mut why,
        up,
        front,
        front_sign_only,
    } = candidates;
    if others.is_empty() {
        return found.ok_or_else(|| {
            FitError::Mesh(MeshError::AxesUnclear {
                path: source.to_path_buf(),
                why: why.clone(),
            })
        });
    }
    let misfit = |axes: &FoundAxes, partial_starts: bool| -> Result<f64, FitError> {
        let frame = HeadFrame::fit(target, axes.convention(), source)?;
        Ok(placement_misfit(
            &frame.to_frame_mesh(target),
            &proto.framed,
            &proto.points,
            partial_starts,
        ))
    };
    // The cues' answer against the other way up (both ends open) needs no enlarged
    // starts: such a head is not a face scan, whose size its height misjudges (a front
    // half took 3.6 s a fit with them, 3.2 without, 2.1 unchecked; its misfits the same).
    let has_found = found.is_some();
    let mut tried: Vec<(FoundAxes, f64)> = Vec::new();
    for axes in found.iter().chain(&others) {
        let m = misfit(axes, !has_found)?;
        tried.push((axes.clone(), m));
    }
    let mut pick = choice(&tried, has_found);
    // Where the cues' answer and its flip (or the two fronts of the cues' up) leave it
    // open (neither wins clearly, or the winner fits badly), the cues may be wrong about
    // more than the sign (a head cut short can be deeper than it is tall): then every
    // way up is tried, against the same rival. Where the cues refused outright, every
    // way up was tried already.
    if (has_found || front_sign_only)
        && (!pick.decisive || tried[pick.chosen.unwrap_or(pick.best)].1 > POOR_MISFIT)
    {
        let mut ways: Vec<FoundAxes> = tried.iter().map(|t| t.0.clone()).collect();
        for axes in every_way_up(target, up, front, source) {
            if !ways.iter().any(|w| w.convention() == axes.convention()) {
                ways.push(axes);
            }
        }
        // All with the enlarged starts, the ones tried already again, so each way is
        // measured alike.
        tried = (ways.into_iter())
            .map(|axes| misfit(&axes, true).map(|m| (axes, m)))
            .collect::<Result<_, _>>()?;
        pick = choice(&tried, has_found);
        why = format!("{why}, and no way up the cues left fitted clearly best");
    }
    // Where every way up, each with the front the cues find for it, still fits badly,
    // the front cue may be wrong too (a scan that lacks one side is not mirror-
    // symmetric about its midplane): every front across each up is tried.
    if tried[pick.best].1 > POOR_MISFIT {
        let more: Vec<FoundAxes> = (every_way(up, front).into_iter())
            .filter(|axes| !tried.iter().any(|t| t.0.convention() == axes.convention()))
            .collect();
        if !more.is_empty() {
            for axes in more {
                let m = misfit(&axes, true)?;
                tried.push((axes, m));
            }
            pick = choice(&tried, has_found);
            why = format!("{why}, and every front was tried too, since each way fitted badly");
        }
    }
    let trials: Vec<AxesTrial> = (tried.iter())
        .map(|(a, m)| AxesTrial {
            up: a.up,
            front: a.front,
            misfit: *m,
        })
        .collect();
    let Some(chosen) = pick.chosen else {
        let list = (trials.iter())
            .map(|t| format!("up {} front {}: {:.2}", t.up, t.front, t.misfit))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(FitError::Mesh(MeshError::AxesUnclear {
            path: source.to_path_buf(),
            why: format!(
                "{why}; laid over the prototype, no way up fits it much better than another (misfits {list})"
            ),
        }));
    };
    let against = pick.rival.map_or(String::new(), |r| {
        let o = &trials[r];
        format!(" against {:.2} up {} front {}", o.misfit, o.up, o.front)
    });
    let (mut axes, m) = tried.swap_remove(chosen);
    axes.how = format!(
        "detected; {why}, so the prototype was laid over it each way: misfit {m:.2}{against}"
    );
    axes.trials = trials;
    Ok(axes)
}

/// Which way tried to take ([`choose_axes`]), by index into the trials.
struct Choice {
    /// The lowest misfit.
    best: usize,
    /// What the best must beat by [`ORIENT_MARGIN`]: the cues' answer (the first trial)
    /// where there is one, else the runner-up.
    rival: Option<usize>,
    /// The best, where it beat its rival so; the cues' answer where that stands; none.
    chosen: Option<usize>,
    decisive: bool,
}

fn choice(tried: &[(FoundAxes, f64)], has_found: bool) -> Choice {
    let mut order: Vec<usize> = (0..tried.len()).collect();
    order.sort_by(|&a, &b| tried[a].1.total_cmp(&tried[b].1));
    let best = order[0];
    let rival = if has_found && best != 0 {
        Some(0)
    } else {
        order.get(1).copied()
    };
    let decisive = rival.is_none_or(|r| tried[best].1 < ORIENT_MARGIN * tried[r].1);
    let chosen = match (decisive, has_found) {
        (true, _) => Some(best),
        (false, true) => Some(0),
        (false, false) => None,
    };
    Choice {
        best,
        rival,
        chosen,
        decisive,
    }
}
