//! Builds the C shim over libsimavr (csrc/shim.c) when Debian's
//! libsimavr-dev is installed; without it the binary only says what to
//! install (so that the rest of the workspace builds on any machine).

fn main() {
    println!("cargo::rustc-check-cfg=cfg(simavr)");
    println!("cargo::rerun-if-changed=csrc/shim.c");
    println!("cargo::rerun-if-env-changed=HORTON_HIL_WITHOUT_SIMAVR");
    let include = std::path::Path::new("/usr/include/simavr");
    let without = std::env::var_os("HORTON_HIL_WITHOUT_SIMAVR").is_some();
    if without || !include.join("sim_avr.h").exists() {
        println!(
            "cargo::warning=libsimavr-dev is not installed: horton-hil is built without simavr \
             (apt-get install simavr libsimavr-dev libelf-dev)"
        );
        return;
    }
    cc::Build::new()
        .file("csrc/shim.c")
        .include(include)
        .warnings(true)
        .flag_if_supported("-Wno-unused-parameter")
        .compile("horton_hil_shim");
    println!("cargo::rustc-link-lib=simavr");
    println!("cargo::rustc-link-lib=elf");
    println!("cargo::rustc-cfg=simavr");
}
