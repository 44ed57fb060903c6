//! Compiles `proto/dexwm.proto` without a system `protoc`: protox parses it into
//! a descriptor set, which becomes both the Rust types (prost) and the schema
//! bytes stored in every MCAP file (readers decode from it, not from our code).
use std::{env, fs, path::PathBuf};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto/dexwm.proto");
    let fds = protox::compile(["dexwm.proto"], ["proto"])?;
    let out = PathBuf::from(env::var("OUT_DIR")?);
    fs::write(out.join("dexwm_descriptor.bin"), prost::Message::encode_to_vec(&fds))?;
    prost_build::Config::new().compile_fds(fds)?;
    Ok(())
}
