//! The C++ bridges. Every `cxx` type stays inside this module; callers see plain Rust types and
//! [`BridgeError`] for anything the C++ side threw.

pub mod bundle_adjustment;
mod ceres;
pub mod cgal;
pub mod global_positioning;
pub mod isolated;
pub mod solver;

/// An error raised on the C++ side (a thrown exception or a failed precondition), carried as text.
#[derive(Debug, thiserror::Error)]
#[error("{context}: {message}")]
pub struct BridgeError {
    /// What was being done ("bundle adjustment", "Delaunay triangulation", ...).
    pub context: &'static str,
    /// The C++ exception's `what()`.
    pub message: String,
}
