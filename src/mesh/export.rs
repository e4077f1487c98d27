//! Writing meshes: OBJ with vertex colours and normals, and glTF 2.0 binary (.glb) built from
//! the `gltf::json` types (gltf 1.x re-exports gltf-json, so no extra dependency). Both are
//! written atomically: to a temporary file in the same folder, then renamed.

use std::borrow::Cow;
use std::fmt::Write as _;
use std::path::Path;

use gltf::json;
use json::validation::{Checked, USize64};

use super::trimesh::TriMesh;
use super::MeshError;

fn io_err(path: &Path, source: std::io::Error) -> MeshError {
    MeshError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` through a temporary sibling and a rename, so a reader never sees
/// a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), MeshError> {
    crate::io::write_atomic(path, bytes).map_err(|e| io_err(path, e))
}

fn checked(mesh: &TriMesh, path: &Path) -> Result<(), MeshError> {
    mesh.validate().map_err(|message| MeshError::Invalid {
        path: path.to_path_buf(),
        message,
    })
}

/// Writes an OBJ: `v x y z [r g b]` (colours when present), `vn` per vertex (the mesh's normals,
/// else area-weighted ones), and `f a//a b//b c//c`. Coordinates are written with Rust's
/// shortest round-trip formatting, so they read back bit-exact in f64.
pub fn write_obj(path: impl AsRef<Path>, mesh: &TriMesh) -> Result<(), MeshError> {
    let path = path.as_ref();
    checked(mesh, path)?;
    let normals = mesh
        .normals
        .clone()
        .unwrap_or_else(|| mesh.vertex_normals());
    let mut s = String::with_capacity(mesh.positions.len() * 64 + mesh.faces.len() * 32);
    s.push_str("# glomesh\n");
    for (i, p) in mesh.positions.iter().enumerate() {
        let _ = write!(s, "v {} {} {}", p[0], p[1], p[2]);
        if let Some(c) = &mesh.colors {
            let _ = write!(s, " {} {} {}", c[i][0], c[i][1], c[i][2]);
        }
        s.push('\n');
    }
    for n in &normals {
        let _ = writeln!(s, "vn {} {} {}", n[0], n[1], n[2]);
    }
    for f in &mesh.faces {
        let [a, b, c] = f.map(|v| v + 1);
        let _ = writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}");
    }
    write_atomic(path, s.as_bytes())
}

/// Writes a binary little-endian PLY: `x y z` as double (bit-exact), `red green blue` as uchar
/// (when the mesh has colours, sRGB-agnostic: the values × 255), and faces as `uchar count,
/// int indices` (the layout meshlab, Open3D and CloudCompare read).
pub fn write_ply_mesh(path: impl AsRef<Path>, mesh: &TriMesh) -> Result<(), MeshError> {
    let path = path.as_ref();
    checked(mesh, path)?;
    let mut header = String::from("ply\nformat binary_little_endian 1.0\ncomment glomesh\n");
    let _ = writeln!(header, "element vertex {}", mesh.positions.len());
    header.push_str("property double x\nproperty double y\nproperty double z\n");
    if mesh.colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    let _ = writeln!(header, "element face {}", mesh.faces.len());
    header.push_str("property list uchar int vertex_indices\nend_header\n");
    let mut out = header.into_bytes();
    for (i, p) in mesh.positions.iter().enumerate() {
        p.iter()
            .for_each(|c| out.extend_from_slice(&c.to_le_bytes()));
        if let Some(colors) = &mesh.colors {
            out.extend(colors[i].map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8));
        }
    }
    for f in &mesh.faces {
        out.push(3);
        f.iter()
            .for_each(|&v| out.extend_from_slice(&(v as i32).to_le_bytes()));
    }
    write_atomic(path, &out)
}

/// Writes `mesh` in the format its extension names: `.obj`, `.glb` or `.ply`.
pub fn write_mesh(path: impl AsRef<Path>, mesh: &TriMesh) -> Result<(), MeshError> {
    let path = path.as_ref();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("obj") => write_obj(path, mesh),
        Some("glb") => write_glb(path, mesh),
        Some("ply") => write_ply_mesh(path, mesh),
        _ => Err(MeshError::Input(format!(
            "{}: write .obj, .glb or .ply",
            path.display()
        ))),
    }
}

/// Writes a glTF 2.0 binary: one mesh, one triangle primitive with POSITION (f32, with the
/// min/max the spec requires), NORMAL (the mesh's, else area-weighted; zero normals replaced
/// by +z since glTF requires unit normals), COLOR_0 (f32 RGB, when present) and u32 indices.
pub fn write_glb(path: impl AsRef<Path>, mesh: &TriMesh) -> Result<(), MeshError> {
    let path = path.as_ref();
    checked(mesh, path)?;
    let normals: Vec<[f64; 3]> = mesh
        .normals
        .clone()
        .unwrap_or_else(|| mesh.vertex_normals())
        .into_iter()
        .map(|n| if n == [0.0; 3] { [0.0, 0.0, 1.0] } else { n })
        .collect();
    let n = mesh.positions.len();
    let mut bin: Vec<u8> = Vec::new();
    let mut root = json::Root::default();
    root.asset.generator = Some("glomesh".to_string());
    let buffer = root.push(json::Buffer {
        byte_length: USize64(0),
        name: None,
        uri: None,
        extensions: None,
        extras: Default::default(),
    });
    let push_view =
        |root: &mut json::Root, bin: &mut Vec<u8>, data: &[u8], target: json::buffer::Target| {
            while bin.len() % 4 != 0 {
                bin.push(0);
            }
            let offset = bin.len();
            bin.extend_from_slice(data);
            root.push(json::buffer::View {
                buffer,
                byte_length: USize64(data.len() as u64),
                byte_offset: Some(USize64(offset as u64)),
                byte_stride: None,
                name: None,
                target: Some(Checked::Valid(target)),
                extensions: None,
                extras: Default::default(),
            })
        };
    let vec3_accessor = |root: &mut json::Root,
                         view: json::Index<json::buffer::View>,
                         min_max: Option<([f32; 3], [f32; 3])>| {
        root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: Some(USize64(0)),
            count: USize64(n as u64),
            component_type: Checked::Valid(json::accessor::GenericComponentType(
                json::accessor::ComponentType::F32,
            )),
            extensions: None,
            extras: Default::default(),
            type_: Checked::Valid(json::accessor::Type::Vec3),
            min: min_max.map(|m| json::Value::from(m.0.to_vec())),
            max: min_max.map(|m| json::Value::from(m.1.to_vec())),
            name: None,
            normalized: false,
            sparse: None,
        })
    };
    let to_f32 = |v: &[[f64; 3]]| -> Vec<u8> {
        v.iter()
            .flat_map(|p| p.iter().flat_map(|&c| (c as f32).to_le_bytes()))
            .collect()
    };
    let positions_f32: Vec<[f32; 3]> = mesh.positions.iter().map(|p| p.map(|c| c as f32)).collect();
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in &positions_f32 {
        for c in 0..3 {
            min[c] = min[c].min(p[c]);
            max[c] = max[c].max(p[c]);
        }
    }
    if n == 0 {
        (min, max) = ([0.0; 3], [0.0; 3]);
    }
    let mut attributes = std::collections::BTreeMap::new();
    let view = push_view(
        &mut root,
        &mut bin,
        &to_f32(&mesh.positions),
        json::buffer::Target::ArrayBuffer,
    );
    let acc = vec3_accessor(&mut root, view, Some((min, max)));
    attributes.insert(Checked::Valid(json::mesh::Semantic::Positions), acc);
    let view = push_view(
        &mut root,
        &mut bin,
        &to_f32(&normals),
        json::buffer::Target::ArrayBuffer,
    );
    let acc = vec3_accessor(&mut root, view, None);
    attributes.insert(Checked::Valid(json::mesh::Semantic::Normals), acc);
    if let Some(colors) = &mesh.colors {
        let view = push_view(
            &mut root,
            &mut bin,
            &to_f32(colors),
            json::buffer::Target::ArrayBuffer,
        );
        let acc = vec3_accessor(&mut root, view, None);
        attributes.insert(Checked::Valid(json::mesh::Semantic::Colors(0)), acc);
    }
    let index_bytes: Vec<u8> = mesh
        .faces
        .iter()
        .flat_map(|f| f.iter().flat_map(|i| i.to_le_bytes()))
        .collect();
    let view = push_view(
        &mut root,
        &mut bin,
        &index_bytes,
        json::buffer::Target::ElementArrayBuffer,
    );
    let indices = root.push(json::Accessor {
        buffer_view: Some(view),
        byte_offset: Some(USize64(0)),
        count: USize64(mesh.faces.len() as u64 * 3),
        component_type: Checked::Valid(json::accessor::GenericComponentType(
            json::accessor::ComponentType::U32,
        )),
        extensions: None,
        extras: Default::default(),
        type_: Checked::Valid(json::accessor::Type::Scalar),
        min: None,
        max: None,
        name: None,
        normalized: false,
        sparse: None,
    });
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    root.buffers[buffer.value()].byte_length = USize64(bin.len() as u64);
    let mesh_index = root.push(json::Mesh {
        extensions: None,
        extras: Default::default(),
        name: None,
        primitives: vec![json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices: Some(indices),
            material: None,
            mode: Checked::Valid(json::mesh::Mode::Triangles),
            targets: None,
        }],
        weights: None,
    });
    let node = root.push(json::Node {
        mesh: Some(mesh_index),
        ..Default::default()
    });
    let scene = root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: None,
        nodes: vec![node],
    });
    root.scene = Some(scene);

    let json_text = json::serialize::to_string(&root).map_err(|e| MeshError::Invalid {
        path: path.to_path_buf(),
        message: format!("glTF JSON: {e}"),
    })?;
    let mut json_bytes = json_text.into_bytes();
    while json_bytes.len() % 4 != 0 {
        json_bytes.push(b' ');
    }
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: (12 + 8 + json_bytes.len() + 8 + bin.len()) as u32,
        },
        json: Cow::Owned(json_bytes),
        bin: Some(Cow::Owned(bin)),
    };
    let bytes = glb.to_vec().map_err(|e| MeshError::Invalid {
        path: path.to_path_buf(),
        message: format!("glb: {e}"),
    })?;
    write_atomic(path, &bytes)
}
