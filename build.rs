//! Embeds the libtorch library directory as an rpath, so `seakeep` and the test binaries run without a
//! hand-set LD_LIBRARY_PATH. torch-sys finds libtorch through LIBTORCH (set by the Makefile from
//! scripts/libtorch.sh, or by a user with their own libtorch).
fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-env-changed=LIBTORCH_LIB");
    let lib = std::env::var("LIBTORCH_LIB")
        .ok()
        .or_else(|| std::env::var("LIBTORCH").ok().map(|d| format!("{d}/lib")));
    if let Some(lib) = lib {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
    // The libtorch version we compile against, reported by `GET /v1/version`.
    let version = std::env::var("LIBTORCH")
        .ok()
        .and_then(|d| {
            std::fs::read_to_string(format!("{d}/include/torch/headeronly/version.h")).ok()
        })
        .map(|h| {
            let part = |name: &str| {
                h.lines()
                    .find_map(|l| l.strip_prefix(&format!("#define TORCH_VERSION_{name} ")))
                    .map(|v| v.trim().to_string())
                    .unwrap_or_else(|| "?".into())
            };
            format!("{}.{}.{}", part("MAJOR"), part("MINOR"), part("PATCH"))
        })
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=SEAKEEP_LIBTORCH_VERSION={version}");
    // The git revision a run was trained with is recorded in its metadata.
    println!("cargo:rerun-if-changed=.git/HEAD");
    println!("cargo:rerun-if-changed=.git/logs/HEAD");
    let rev = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=SEAKEEP_GIT_REV={rev}");
}
