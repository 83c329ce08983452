//! Every WGSL module the crate compiles parses and validates with naga, all failures
//! reported at once; every file under `shaders/` is embedded; the Pod mirrors match
//! the WGSL layouts.

use std::path::Path;

use facemorph::gpu::{layout, shaders};

fn validate(src: &str) -> Result<naga::Module, String> {
    let module = naga::front::wgsl::parse_str(src).map_err(|e| e.emit_to_string(src))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .map_err(|e| e.emit_to_string(src))?;
    Ok(module)
}

#[test]
fn every_shader_file_validates_and_is_embedded() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut failures = Vec::new();
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "wgsl") {
            continue;
        }
        count += 1;
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        let src = std::fs::read_to_string(&path).unwrap();
        match shaders::ALL.iter().find(|(n, _)| *n == name) {
            None => failures.push(format!("{name} is not embedded in gpu::shaders::ALL")),
            Some((_, embedded)) if *embedded != src => {
                failures.push(format!("{name}: embedded copy is stale"))
            }
            _ => {}
        }
    }
    assert!(count >= 1, "no shaders found in {}", dir.display());
    assert_eq!(
        count,
        shaders::ALL.len(),
        "gpu::shaders::ALL lists a file that is not in shaders/"
    );
    // Every module the crate compiles (some are files put together).
    for (name, src) in shaders::modules() {
        if let Err(e) = validate(&src) {
            failures.push(format!("{name}:\n{e}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn a_broken_shader_is_caught() {
    // The validator above must be able to fail.
    assert!(validate("@compute @workgroup_size(1) fn main() { let x: f32 = 1u; }").is_err());
}

fn struct_size(module: &naga::Module, name: &str) -> u32 {
    module
        .types
        .iter()
        .find_map(|(_, t)| match &t.inner {
            naga::TypeInner::Struct { span, .. } if t.name.as_deref() == Some(name) => Some(*span),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no struct {name}"))
}

#[test]
fn pod_mirrors_match_the_wgsl_layouts() {
    let m = validate(shaders::TRANSFORM_POINTS).unwrap();
    assert_eq!(
        struct_size(&m, "Params") as usize,
        std::mem::size_of::<layout::TransformParams>()
    );
    assert_eq!(std::mem::size_of::<layout::PaddedPoint>(), 16);
    let m = validate(shaders::POPULATION).unwrap();
    assert_eq!(
        struct_size(&m, "Params") as usize,
        std::mem::size_of::<layout::PopulationParams>()
    );
    assert_eq!(struct_size(&m, "Block"), 16);
    assert_eq!(std::mem::size_of::<layout::PopulationBlock>(), 256);
}
