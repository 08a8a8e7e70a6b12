//! Embeds `$LIBTORCH/lib` as an rpath in this package's binaries and tests, so that they run with no
//! environment variable set. Every crate that links tch uses this file as its build script
//! (`build = "../lemo-body/build.rs"`). `cargo xtask` sets `LIBTORCH` to the set-up venv's torch.
fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if let Some(dir) = std::env::var_os("LIBTORCH") {
        let lib = std::path::Path::new(&dir).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
