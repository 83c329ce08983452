//! Integration tests: one binary, one module per area (ripgrep's layout).

mod support;

mod cli;
mod dense;
mod detect;
mod evaluator;
mod fit;
mod frame;
mod fuzz;
mod gpu;
mod muscle;
mod obj;
mod orient;
mod prototype;
mod render;
mod rig;
mod sampling;
mod shaders;
mod topology;
