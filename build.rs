//! Compiles the thin C++ layer over Ceres and CGAL (cpp/) through `cxx` and links the Debian libraries.
//!
//! CGAL wants `-frounding-math` with GCC (its interval arithmetic relies on the rounding mode), and its
//! EPICK kernel's exact fallback needs GMP. Ceres 2.1 from Debian links glog. The C++ is always built
//! optimized: CGAL and Ceres templates at -O0 are 10-50x slower, which would make the tests crawl.

fn main() {
    let bridges = ["src/bridge/ceres.rs", "src/bridge/cgal.rs"];
    let sources = ["cpp/ceres_bridge.cc", "cpp/cgal_bridge.cc"];

    let mut build = cxx_build::bridges(bridges);
    build
        .files(sources)
        .std("c++17")
        .include("cpp")
        .include("/usr/include/eigen3")
        .opt_level(2)
        .define("NDEBUG", None)
        .flag_if_supported("-frounding-math")
        .flag_if_supported("-Wno-unused-parameter")
        .warnings(false);
    build.compile("glomesh_cpp");

    for lib in ["ceres", "glog", "gflags", "gmp"] {
        println!("cargo:rustc-link-lib={lib}");
    }
    for path in bridges.iter().chain(sources.iter()) {
        println!("cargo:rerun-if-changed={path}");
    }
    println!("cargo:rerun-if-changed=cpp/ceres_bridge.h");
    println!("cargo:rerun-if-changed=cpp/ceres_costs.h");
    println!("cargo:rerun-if-changed=cpp/cgal_bridge.h");
}
