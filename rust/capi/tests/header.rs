//! include/pneuctl.h is cbindgen's output for this crate: regenerated here
//! and compared, so a change of the ABI fails until the header (checked in,
//! seen in review) is updated with
//! `PNEUCTL_BLESS=1 cargo test -p pneuctl-capi --test header`.

use std::path::Path;

#[test]
fn the_checked_in_header_is_cbindgens_output() {
    let krate = Path::new(env!("CARGO_MANIFEST_DIR"));
    let root = krate.join("../..");
    let config = cbindgen::Config::from_file(root.join("cbindgen.toml")).expect("cbindgen.toml reads");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(krate)
        .with_config(config)
        .generate()
        .expect("cbindgen parses rust/capi")
        .write(&mut generated);
    let path = root.join("include/pneuctl.h");
    if std::env::var_os("PNEUCTL_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &generated).unwrap();
    }
    let checked_in = std::fs::read(&path).unwrap_or_default();
    assert!(
        checked_in == generated,
        "include/pneuctl.h differs from cbindgen's output for rust/capi (the ABI changed?): review the change and \
         update the header with `PNEUCTL_BLESS=1 cargo test -p pneuctl-capi --test header`"
    );
}
