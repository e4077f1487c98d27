//! Ceres bridge (placeholder until the bundle adjustment lands).
#[cxx::bridge(namespace = "glomesh")]
mod ffi {
    unsafe extern "C++" {
        include!("ceres_bridge.h");
        fn ceres_version() -> String;
    }
}
