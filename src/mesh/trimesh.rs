//! The triangle-mesh type shared by readers, writers, marching tetrahedra and quality reports,
//! and its combinatorial adjacency.

use std::collections::HashMap;

/// An indexed triangle mesh in f64 (SPEC §0: f64 on the CPU).
///
/// Invariants that [`TriMesh::validate`] checks (readers guarantee them; meshes built by hand
/// should be validated before they reach code that indexes): all positions finite, all face
/// indices `< positions.len()`, `normals`/`colors` (when present) one per vertex.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub positions: Vec<[f64; 3]>,
    /// Triangles as vertex indices; counter-clockwise seen from outside (normals point out).
    pub faces: Vec<[u32; 3]>,
    /// Optional per-vertex normals (unit length when produced here).
    pub normals: Option<Vec<[f64; 3]>>,
    /// Optional per-vertex linear RGB colours in [0, 1].
    pub colors: Option<Vec<[f64; 3]>>,
}

/// The faces around one undirected edge.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EdgeFaces {
    /// The edge, smaller vertex index first.
    pub edge: [u32; 2],
    /// Indices of the faces that contain this edge (1: boundary, 2: manifold, ≥ 3: non-manifold).
    pub faces: Vec<u32>,
}

impl TriMesh {
    /// A mesh from positions and faces, without normals or colours.
    pub fn new(positions: Vec<[f64; 3]>, faces: Vec<[u32; 3]>) -> Self {
        Self {
            positions,
            faces,
            normals: None,
            colors: None,
        }
    }

    /// The mesh of `faces` (indices into this mesh) with only the vertices they use, in the
    /// order of first use, their colours and normals carried along.
    pub fn with_faces(&self, faces: &[[u32; 3]]) -> TriMesh {
        self.with_faces_and_origin(faces).0
    }

    /// As [`TriMesh::with_faces`], with the index in this mesh of each vertex kept.
    pub fn with_faces_and_origin(&self, faces: &[[u32; 3]]) -> (TriMesh, Vec<u32>) {
        let mut remap = vec![u32::MAX; self.positions.len()];
        let mut order = Vec::new();
        for f in faces {
            for &v in f {
                if remap[v as usize] == u32::MAX {
                    remap[v as usize] = order.len() as u32;
                    order.push(v as usize);
                }
            }
        }
        let pick = |values: &Vec<[f64; 3]>| order.iter().map(|&v| values[v]).collect();
        let mesh = TriMesh {
            positions: pick(&self.positions),
            faces: faces.iter().map(|f| f.map(|v| remap[v as usize])).collect(),
            normals: self.normals.as_ref().map(pick),
            colors: self.colors.as_ref().map(pick),
        };
        (mesh, order.into_iter().map(|v| v as u32).collect())
    }

    /// Checks the invariants of the type; the message names the first offending element.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(i) = self
            .positions
            .iter()
            .position(|p| p.iter().any(|c| !c.is_finite()))
        {
            return Err(format!(
                "vertex {i} has a non-finite coordinate {:?}",
                self.positions[i]
            ));
        }
        let n = self.positions.len();
        if let Some(f) = self
            .faces
            .iter()
            .position(|f| f.iter().any(|&v| v as usize >= n))
        {
            return Err(format!(
                "face {f} has vertex index out of range {:?} (mesh has {n} vertices)",
                self.faces[f]
            ));
        }
        for (name, attr) in [("normals", &self.normals), ("colors", &self.colors)] {
            if let Some(a) = attr {
                if a.len() != n {
                    return Err(format!("{} {name} for {n} vertices", a.len()));
                }
                if let Some(i) = a.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
                    return Err(format!("{name} of vertex {i} is not finite"));
                }
            }
        }
        Ok(())
    }

    /// Unnormalized normal of face `f`: (v1 − v0) × (v2 − v0), length = twice the area.
    pub fn face_normal_raw(&self, f: usize) -> [f64; 3] {
        let [a, b, c] = self.faces[f].map(|v| self.positions[v as usize]);
        cross(sub(b, a), sub(c, a))
    }

    /// Area-weighted vertex normals, unit length (zero for vertices without a non-degenerate face).
    pub fn vertex_normals(&self) -> Vec<[f64; 3]> {
        let mut normals = vec![[0.0; 3]; self.positions.len()];
        for (f, face) in self.faces.iter().enumerate() {
            let n = self.face_normal_raw(f);
            for &v in face {
                normals[v as usize] = add(normals[v as usize], n);
            }
        }
        for n in &mut normals {
            let l = norm(*n);
            if l > 0.0 {
                *n = scale(*n, 1.0 / l);
            }
        }
        normals
    }

    /// Signed enclosed volume (divergence theorem); positive for a closed mesh with outward normals.
    pub fn signed_volume(&self) -> f64 {
        self.faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|v| self.positions[v as usize]);
                dot(a, cross(b, c)) / 6.0
            })
            .sum()
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.faces.len())
            .map(|f| 0.5 * norm(self.face_normal_raw(f)))
            .sum()
    }
}

/// Every undirected edge with the faces around it, sorted by edge.
pub fn edge_faces(faces: &[[u32; 3]]) -> Vec<EdgeFaces> {
    let mut half: Vec<([u32; 2], u32)> = Vec::with_capacity(faces.len() * 3);
    for (f, t) in faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            half.push(([a.min(b), a.max(b)], f as u32));
        }
    }
    half.sort_unstable();
    let mut out: Vec<EdgeFaces> = Vec::new();
    for (edge, f) in half {
        match out.last_mut() {
            Some(last) if last.edge == edge => last.faces.push(f),
            _ => out.push(EdgeFaces {
                edge,
                faces: vec![f],
            }),
        }
    }
    out
}

/// The unique undirected edges, smaller index first, sorted.
pub fn unique_edges(faces: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut edges: Vec<[u32; 2]> = faces
        .iter()
        .flat_map(|t| (0..3).map(move |k| [t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3])]))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    edges
}

/// Sorted unique neighbours of each vertex over the edges of `faces`.
pub fn vertex_neighbors(vertex_count: usize, faces: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut nbrs = vec![Vec::new(); vertex_count];
    for [a, b] in unique_edges(faces) {
        nbrs[a as usize].push(b);
        nbrs[b as usize].push(a);
    }
    for n in &mut nbrs {
        n.sort_unstable();
    }
    nbrs
}

/// `faces` with every pinched vertex split: where the faces around a vertex form several fans
/// (groups joined through edges at that vertex), each fan past the first gets a vertex of its
/// own, numbered from `vertex_count` on. Returns the faces and, for each vertex of the result,
/// the input vertex it copies.
pub fn split_pinched_vertices(
    vertex_count: usize,
    faces: &[[u32; 3]],
) -> (Vec<[u32; 3]>, Vec<u32>) {
    let mut around = vec![Vec::new(); vertex_count];
    for (f, face) in faces.iter().enumerate() {
        for &v in face {
            around[v as usize].push(f as u32);
        }
    }
    let mut out = faces.to_vec();
    let mut origin: Vec<u32> = (0..vertex_count as u32).collect();
    for (v, incident) in around.iter().enumerate() {
        // Union-find over the incident faces, joined by the other vertex of a shared edge.
        let mut parent: Vec<usize> = (0..incident.len()).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let mut by_neighbour: std::collections::HashMap<u32, usize> = Default::default();
        for (k, &f) in incident.iter().enumerate() {
            for u in faces[f as usize] {
                if u as usize == v {
                    continue;
                }
                if let Some(&j) = by_neighbour.get(&u) {
                    let (a, b) = (root(&mut parent, k), root(&mut parent, j));
                    parent[a] = b;
                } else {
                    by_neighbour.insert(u, k);
                }
            }
        }
        let mut copy_of_root: std::collections::HashMap<usize, u32> = Default::default();
        let first = (!incident.is_empty()).then(|| root(&mut parent, 0));
        for (k, &f) in incident.iter().enumerate() {
            let r = root(&mut parent, k);
            if Some(r) == first {
                continue;
            }
            let copy = *copy_of_root.entry(r).or_insert_with(|| {
                origin.push(v as u32);
                (origin.len() - 1) as u32
            });
            for w in &mut out[f as usize] {
                if *w as usize == v {
                    *w = copy;
                }
            }
        }
    }
    (out, origin)
}

/// Counts of boundary edges (one face) and non-manifold edges (three or more faces).
pub fn boundary_and_non_manifold_edges(faces: &[[u32; 3]]) -> (usize, usize) {
    let ef = edge_faces(faces);
    let boundary = ef.iter().filter(|e| e.faces.len() == 1).count();
    let non_manifold = ef.iter().filter(|e| e.faces.len() >= 3).count();
    (boundary, non_manifold)
}

/// Whether every edge is shared by exactly two faces with opposite directions (a closed,
/// edge-manifold, consistently oriented surface).
pub fn is_closed_and_oriented(faces: &[[u32; 3]]) -> bool {
    let mut directed: HashMap<(u32, u32), u32> = HashMap::with_capacity(faces.len() * 3);
    for t in faces {
        for k in 0..3 {
            *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    directed
        .iter()
        .all(|(&(a, b), &n)| n == 1 && directed.get(&(b, a)) == Some(&1))
}

/// Number of connected components of the faces, faces being connected through shared vertices.
/// Vertices used by no face are not counted.
pub fn connected_components(vertex_count: usize, faces: &[[u32; 3]]) -> usize {
    let root = vertex_components(vertex_count, faces);
    let mut used = vec![false; vertex_count];
    faces
        .iter()
        .flatten()
        .for_each(|&v| used[v as usize] = true);
    (0..vertex_count)
        .filter(|&v| used[v] && root[v] == v as u32)
        .count()
}

/// The component of each vertex (union–find over the faces' edges): the index of one vertex
/// of its component, the same for every vertex of it; an unused vertex is its own.
pub fn vertex_components(vertex_count: usize, faces: &[[u32; 3]]) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..vertex_count as u32).collect();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            let p = parent[parent[x as usize] as usize];
            parent[x as usize] = p;
            x = p;
        }
        x
    }
    for t in faces {
        let r0 = find(&mut parent, t[0]);
        for &v in &t[1..] {
            let r = find(&mut parent, v);
            if r != r0 {
                parent[r as usize] = r0;
            }
        }
    }
    (0..vertex_count as u32)
        .map(|v| find(&mut parent, v))
        .collect()
}

pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub(crate) fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub(crate) fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
pub(crate) fn add_assign(a: &mut [f64; 3], b: [f64; 3]) {
    a[0] += b[0];
    a[1] += b[1];
    a[2] += b[2];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pinched_vertex_gets_one_copy_per_extra_fan() {
        // Two triangles meeting only at vertex 0, and a third sharing an edge with the first.
        let faces = [[0, 1, 2], [0, 3, 4], [0, 2, 5]];
        let (split, origin) = split_pinched_vertices(6, &faces);
        assert_eq!(origin, vec![0, 1, 2, 3, 4, 5, 0]);
        assert_eq!(split, vec![[0, 1, 2], [6, 3, 4], [0, 2, 5]]);
        // A manifold fan is left as it is.
        let fan = [[0, 1, 2], [0, 2, 3], [0, 3, 1]];
        assert_eq!(
            split_pinched_vertices(4, &fan),
            (fan.to_vec(), vec![0, 1, 2, 3])
        );
    }
}
