//! Test-time layout check: compile `tests/layout_c.c` against the installed ODE headers with the
//! system C compiler, run it, and compare its report line by line with
//! [`ode_sys::rust_layout_report`]. Skipped (with a message) when no C compiler or no
//! `ode/ode.h` is available; the compile-time `assert!`s in the crate still hold the numbers.

use std::path::PathBuf;
use std::process::Command;

#[test]
fn struct_layout_matches_c_headers() {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/layout_c.c");
    let out_dir = std::env::temp_dir().join(format!("ode-sys-layout-{}", std::process::id()));
    std::fs::create_dir_all(&out_dir).unwrap();
    let exe = out_dir.join("layout_c");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".to_string());
    let status = Command::new(&cc)
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .arg("-lode")
        .status();
    match status {
        Ok(s) if s.success() => {}
        Ok(s) => {
            if std::path::Path::new("/usr/include/ode/ode.h").exists() {
                panic!(
                    "{cc} failed ({s}) compiling {} although ode.h exists",
                    src.display()
                );
            }
            eprintln!("SKIP: no ODE headers (install libode-dev)");
            return;
        }
        Err(e) => {
            eprintln!("SKIP: C compiler {cc:?} not runnable: {e}");
            return;
        }
    }
    let out = Command::new(&exe).output().expect("run layout_c");
    assert!(out.status.success());
    let c_report = String::from_utf8(out.stdout).unwrap();
    let rust_report = ode_sys::rust_layout_report();
    let _ = std::fs::remove_dir_all(&out_dir);
    for (c, r) in c_report.lines().zip(rust_report.lines()) {
        assert_eq!(c, r, "C headers and ode-sys disagree");
    }
    assert_eq!(
        c_report.lines().count(),
        rust_report.lines().count(),
        "report lengths differ"
    );
}
