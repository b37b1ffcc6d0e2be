//! Links the system Open Dynamics Engine (Debian: `apt-get install libode-dev`, 0.16.x, double precision).
//!
//! Order of attempts:
//! 1. `ODE_LIB_DIR` (directory holding `libode.so`/`libode.a`) if set;
//! 2. `pkg-config ode`;
//! 3. a `libode.so` in the usual system library directories, linked as plain `-lode`.
//!
//! If none finds the library the build stops with an explanation instead of a cryptic linker error.

use std::env;
use std::path::{Path, PathBuf};

const HINT: &str = "\
ode-sys: the Open Dynamics Engine library was not found.
  On Debian/Ubuntu install it with:   apt-get install libode-dev
  (ODE 0.16.x built in double precision, which is Debian's default build).
  Or point ODE_LIB_DIR at the directory that contains libode.so.";

fn main() {
    println!("cargo:rerun-if-env-changed=ODE_LIB_DIR");
    println!("cargo:rerun-if-changed=build.rs");

    if let Some(dir) = env::var_os("ODE_LIB_DIR") {
        let dir = PathBuf::from(dir);
        if !has_libode(&dir) {
            panic!(
                "ODE_LIB_DIR={} holds no libode.so/libode.a\n{HINT}",
                dir.display()
            );
        }
        println!("cargo:rustc-link-search=native={}", dir.display());
        println!("cargo:rustc-link-lib=ode");
        return;
    }

    match pkg_config::Config::new()
        .atleast_version("0.16")
        .probe("ode")
    {
        Ok(_) => return, // pkg-config printed the link lines.
        Err(e) => println!("cargo:warning=pkg-config could not find ode ({e}); searching the system library directories"),
    }

    let candidates = [
        "/usr/lib/x86_64-linux-gnu",
        "/usr/lib/aarch64-linux-gnu",
        "/usr/lib64",
        "/usr/lib",
        "/usr/local/lib",
    ];
    match candidates.iter().map(Path::new).find(|d| has_libode(d)) {
        Some(dir) => {
            println!("cargo:rustc-link-search=native={}", dir.display());
            println!("cargo:rustc-link-lib=ode");
        }
        None => panic!("{HINT}"),
    }
}

fn has_libode(dir: &Path) -> bool {
    dir.join("libode.so").exists() || dir.join("libode.a").exists()
}
