//! Compiles the C shim of the variadic FMI logger (`src/logger.c`).
fn main() {
    println!("cargo::rerun-if-changed=src/logger.c");
    cc::Build::new()
        .file("src/logger.c")
        .warnings(true)
        .compile("cosim_master_logger");
}
