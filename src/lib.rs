//! facemorph: fits a rigged prototype head onto any target head automatically, so that
//! facial animation made for the prototype works on the target.
//!
//! It implements Bui, Poel, Heylen and Nijholt, *Automatic face morphing for
//! transferring facial animation*: RBF networks morph the prototype onto the target
//! from pairs of feature points, a genetic algorithm finds the feature points that
//! cannot be detected, and the prototype's muscles are carried to the morphed face.
//!
//! Modules by concept, dependencies pointing one way: [`mesh`] → [`detect`] → [`rig`];
//! [`gpu`] beside them, the population evaluators in [`eval`] and [`gpu`], [`bench`]
//! measuring them; [`cli`] on top.

pub mod batch;
pub mod bench;
pub mod cli;
pub mod dense;
pub mod detect;
pub mod eval;
pub mod export;
pub mod fit;
pub mod ga;
pub mod gpu;
pub mod mesh;
pub mod muscle;
pub mod rbf;
pub mod render;
pub mod rig;
pub mod sampling;
pub mod score;
pub mod synthetic;
