//! Meshes: marching tetrahedra, smoothers, quality, export.
