//! The paper's error function (§4, DESIGN §3 "Error function"): sampling planes through
//! the vertical line at the target's top of head, the samples where each plane's front
//! half meets the surface at given heights (by the paper's walk along edges, and by a
//! per-triangle scatter), the error E between morphed and target samples, and
//! cylindrical projection onto the target.

mod error;
mod grid;
mod lanes;
mod projection;
mod walk;

pub use error::{SamplingParams, SamplingSetup, sample_error};
pub use grid::{MISSING, SampleGrid, ScatterScratch, ScatterWork};
pub use lanes::{LANES, LaneScratch, Lanes, VertexLanes, sample_error_lanes};
pub use projection::RangeImage;
pub use walk::PlaneWalker;
