//! Generates the gRPC code of `quadmanip/v1/env.proto` and `dm_env_rpc/v1/dm_env_rpc.proto`
//! into OUT_DIR with protoc from `PROTOC` or the `protoc-bin-vendored` crate (no download).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    if std::env::var_os("PROTOC").is_none() {
        // SAFETY-free: build scripts are single-threaded here.
        let protoc = protoc_bin_vendored::protoc_bin_path()?;
        // Only this build script's own process environment is changed.
        unsafe_set_protoc(&protoc);
    }
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    let protos = [
        "quadmanip/v1/env.proto",
        "dm_env_rpc/v1/dm_env_rpc.proto",
        "google/rpc/status.proto",
    ];
    for p in protos {
        println!("cargo:rerun-if-changed={p}");
    }
    // google/protobuf/any.proto comes with the vendored protoc.
    let wkt = protoc_bin_vendored::include_path()?;
    tonic_prost_build::configure()
        .file_descriptor_set_path(out.join("quadmanip_v1_descriptor.bin"))
        .compile_protos(&["quadmanip/v1/env.proto"], &["."])?;
    tonic_prost_build::configure()
        .file_descriptor_set_path(out.join("dm_env_rpc_v1_descriptor.bin"))
        .extern_path(".google.rpc.Status", "::tonic_types::pb::Status")
        .compile_protos(
            &[std::path::PathBuf::from("dm_env_rpc/v1/dm_env_rpc.proto")],
            &[std::path::PathBuf::from("."), wkt],
        )?;
    Ok(())
}

#[allow(unsafe_code)]
fn unsafe_set_protoc(p: &std::path::Path) {
    // SAFETY: called before any other thread exists in this build script.
    unsafe { std::env::set_var("PROTOC", p) };
}
