//! Neural networks from scratch: GEMM on nalgebra storage, MLP with backprop, Adam.

pub mod adam;
pub mod gemm;
pub mod kernels;
pub mod mlp;
pub mod par;
pub mod tanh;

pub use adam::{Adam, AdamParams};
pub use mlp::{Mlp, OutAct, Workspace};
