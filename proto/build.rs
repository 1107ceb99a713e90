//! Generates the gRPC code from `quadmanip/v1/env.proto` into OUT_DIR with protoc from
//! `PROTOC` or the `protoc-bin-vendored` crate (no download).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    if std::env::var_os("PROTOC").is_none() {
        // SAFETY-free: build scripts are single-threaded here.
        let protoc = protoc_bin_vendored::protoc_bin_path()?;
        // Only this build script's own process environment is changed.
        unsafe_set_protoc(&protoc);
    }
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    println!("cargo:rerun-if-changed=quadmanip/v1/env.proto");
    tonic_prost_build::configure()
        .file_descriptor_set_path(out.join("quadmanip_v1_descriptor.bin"))
        .compile_protos(&["quadmanip/v1/env.proto"], &["."])?;
    Ok(())
}

#[allow(unsafe_code)]
fn unsafe_set_protoc(p: &std::path::Path) {
    // SAFETY: called before any other thread exists in this build script.
    unsafe { std::env::set_var("PROTOC", p) };
}
