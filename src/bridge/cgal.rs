//! CGAL bridge (placeholder until the Delaunay wrappers land).
#[cxx::bridge(namespace = "glomesh")]
mod ffi {
    unsafe extern "C++" {
        include!("cgal_bridge.h");
        fn cgal_version() -> String;
    }
}
