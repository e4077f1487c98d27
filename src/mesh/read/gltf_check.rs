//! Checks of a glTF/glb file before the gltf crate reads it. The crate sizes a buffer by the
//! GLB header's chunk length (a garbled length asked for 3.4 GB) and indexes its accessor list
//! with a primitive's attribute index unchecked (a panic in gltf-json's validation): both are
//! caught here, with the element named.

use std::path::Path;

use serde_json::Value;

use super::parse_err;
use crate::mesh::MeshError;

const GLB_MAGIC: &[u8; 4] = b"glTF";
const JSON_CHUNK: u32 = 0x4E4F_534A;

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?))
}

/// The JSON of a glb (header and chunk lengths checked against the file), or the whole file.
fn json_part<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a [u8], MeshError> {
    if !bytes.starts_with(GLB_MAGIC) {
        return Ok(bytes);
    }
    let bad = |what: String| parse_err(path, format!("glTF: glb {what}"));
    let header = |at| u32_at(bytes, at).ok_or_else(|| bad("header cut short".into()));
    let (version, length) = (header(4)?, header(8)? as usize);
    if version != 2 {
        return Err(bad(format!("version {version}, expected 2")));
    }
    if length > bytes.len() {
        return Err(bad(format!(
            "header says {length} bytes, the file has {}",
            bytes.len()
        )));
    }
    let mut at = 12;
    let mut json = None;
    let mut chunk = 0;
    while at < length {
        let size = header(at)? as usize;
        let kind = header(at + 4)?;
        let start = at + 8;
        if size > length.saturating_sub(start) {
            return Err(bad(format!(
                "chunk {chunk} says {size} bytes, {} are left",
                length.saturating_sub(start)
            )));
        }
        if chunk == 0 {
            if kind != JSON_CHUNK {
                return Err(bad("first chunk is not JSON".into()));
            }
            json = Some(&bytes[start..start + size]);
        }
        at = start + size;
        chunk += 1;
    }
    json.ok_or_else(|| bad("has no JSON chunk".into()))
}

/// Every accessor index a mesh primitive names (attributes, indices, morph targets) must
/// exist. JSON that does not parse is left to the crate's own message.
pub(super) fn check_gltf(path: &Path, bytes: &[u8]) -> Result<(), MeshError> {
    let json = json_part(path, bytes)?;
    let Ok(root) = serde_json::from_slice::<Value>(json) else {
        return Ok(());
    };
    let accessors = root
        .get("accessors")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    let meshes = root.get("meshes").and_then(Value::as_array);
    for (m, mesh) in meshes.into_iter().flatten().enumerate() {
        let primitives = mesh.get("primitives").and_then(Value::as_array);
        for (p, prim) in primitives.into_iter().flatten().enumerate() {
            let mut named: Vec<(String, &Value)> = Vec::new();
            let maps = std::iter::once(prim.get("attributes"))
                .chain(
                    prim.get("targets")
                        .and_then(Value::as_array)
                        .into_iter()
                        .flatten()
                        .map(Some),
                )
                .flatten();
            for map in maps {
                if let Some(map) = map.as_object() {
                    named.extend(map.iter().map(|(k, v)| (format!("attribute {k}"), v)));
                }
            }
            named.extend(prim.get("indices").map(|v| ("indices".to_string(), v)));
            for (what, value) in named {
                let ok = value.as_u64().is_some_and(|i| (i as usize) < accessors);
                if !ok {
                    return Err(parse_err(
                        path,
                        format!(
                            "glTF: mesh {m} primitive {p}: {what} names accessor {value}, the \
                             file has {accessors}"
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glb_lengths_and_accessor_indices_are_checked() {
        let path = Path::new("m.glb");
        let json =
            br#"{"accessors":[{}],"meshes":[{"primitives":[{"attributes":{"POSITION":3}}]}]}"#;
        let err = check_gltf(path, json).unwrap_err().to_string();
        assert!(
            err.contains("mesh 0 primitive 0: attribute POSITION names accessor 3"),
            "{err}"
        );
        let ok = br#"{"accessors":[{}],"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}]}"#;
        assert!(check_gltf(path, ok).is_ok());
        let mut glb = b"glTF".to_vec();
        glb.extend(2u32.to_le_bytes());
        glb.extend(24u32.to_le_bytes());
        glb.extend(0x7fff_ffffu32.to_le_bytes());
        glb.extend(JSON_CHUNK.to_le_bytes());
        glb.extend(b"{}  ");
        let err = check_gltf(path, &glb).unwrap_err().to_string();
        assert!(err.contains("chunk 0 says 2147483647 bytes"), "{err}");
        glb[8..12].copy_from_slice(&1000u32.to_le_bytes());
        let err = check_gltf(path, &glb).unwrap_err().to_string();
        assert!(
            err.contains("header says 1000 bytes, the file has 24"),
            "{err}"
        );
    }
}
