//! Compiles the plugin's C glue against the vendored MuJoCo headers (the
//! exact version the plugin supports: `MUJOCO_VERSION` below, checked at
//! load time against the running library).

fn main() {
    let include = "vendor/mujoco-3.3.7/include";
    println!("cargo:rerun-if-changed=src/plugin.c");
    println!("cargo:rerun-if-changed={include}");
    cc::Build::new()
        .file("src/plugin.c")
        .include(include)
        .flag_if_supported("-std=c11")
        .flag_if_supported("-fexceptions")
        .warnings(true)
        .compile("pneuctl_mujoco_glue");
    println!("cargo:rustc-link-lib=dl");
}
