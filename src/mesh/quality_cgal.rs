//! Face-by-face cross-check of the quality report's classes against CGAL's PMP predicates
//! (SPEC §6): `is_degenerate_triangle_face`, `is_needle_triangle_face`, `is_cap_triangle_face`.
//!
//! Like is compared with like: CGAL's three flags are independent, so each face's independent
//! flags from [`super::face_class`] (collinear, needle, cap) are compared, not the report's
//! exclusive classes; both sides get the same thresholds (needle ratio, cos of the cap angle).

use serde::{Deserialize, Serialize};

use super::face_class::{classify_face_counted, FaceFlags};
use super::quality::QualityOptions;
use super::trimesh::TriMesh;
use super::MeshError;
use crate::bridge::cgal::{cgal_version, face_predicates};

/// Agreement on one class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassAgreement {
    /// Our class name and CGAL's predicate, e.g. "collinear / is_degenerate_triangle_face".
    pub class: String,
    /// Faces with the flag by our exact predicates.
    pub ours: usize,
    /// Faces with the flag by CGAL.
    pub cgal: usize,
    /// Faces where the two disagree.
    pub disagreements: usize,
    /// The first disagreeing face indices (at most [`CrossCheckOptions::max_listed`]).
    pub first_faces: Vec<u32>,
}

/// Limits of [`cgal_cross_check`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CrossCheckOptions {
    /// How many disagreeing face indices to list per class; 8 (enough to look at by hand).
    pub max_listed: usize,
}

impl Default for CrossCheckOptions {
    fn default() -> Self {
        Self { max_listed: 8 }
    }
}

/// The result of [`cgal_cross_check`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CgalCrossCheck {
    /// `CGAL_VERSION_STR` of the bridge.
    pub cgal_version: String,
    /// Faces compared (all faces of the mesh).
    pub faces: usize,
    /// Needle threshold handed to both sides (longest/shortest edge).
    pub needle_ratio: f64,
    /// Cap threshold, degrees, and its cosine as handed to both sides.
    pub cap_angle_deg: f64,
    pub cap_cos: f64,
    /// Collinear/degenerate, needle, cap, in that order.
    pub classes: Vec<ClassAgreement>,
    /// Faces that our f64 filter could not decide and the exact (big-integer) path did:
    /// the borderline faces where plain floating point could have flipped a class.
    pub exact_fallbacks: usize,
}

impl CgalCrossCheck {
    /// Total number of (face, class) disagreements.
    pub fn disagreements(&self) -> usize {
        self.classes.iter().map(|c| c.disagreements).sum()
    }
}

/// Compares every face's classes with CGAL's. The mesh must be valid ([`TriMesh::validate`]);
/// the cap angle must lie in [90°, 180°] (CGAL takes a cosine in [−1, 0]) and the needle ratio be
/// ≥ 1.
pub fn cgal_cross_check(
    mesh: &TriMesh,
    options: &QualityOptions,
    check: &CrossCheckOptions,
) -> Result<CgalCrossCheck, MeshError> {
    mesh.validate().map_err(MeshError::Input)?;
    let th = options.face_thresholds();
    let cap_cos = options.cap_cos();
    let theirs = face_predicates(&mesh.positions, &mesh.faces, options.needle_ratio, cap_cos)
        .map_err(|e| MeshError::Input(e.to_string()))?;
    let mut exact_fallbacks = 0;
    let ours: Vec<FaceFlags> = mesh
        .faces
        .iter()
        .map(|f| {
            let (flags, exact) = classify_face_counted(f.map(|v| mesh.positions[v as usize]), &th);
            exact_fallbacks += usize::from(exact);
            flags
        })
        .collect();
    let compare = |class: &str, our: &dyn Fn(&FaceFlags) -> bool, cgal: &dyn Fn(usize) -> bool| {
        let mut a = ClassAgreement {
            class: class.to_string(),
            ours: 0,
            cgal: 0,
            disagreements: 0,
            first_faces: Vec::new(),
        };
        for (i, f) in ours.iter().enumerate() {
            let (x, y) = (our(f), cgal(i));
            a.ours += usize::from(x);
            a.cgal += usize::from(y);
            if x != y {
                a.disagreements += 1;
                if a.first_faces.len() < check.max_listed {
                    a.first_faces.push(i as u32);
                }
            }
        }
        a
    };
    let classes = vec![
        compare(
            "collinear / is_degenerate_triangle_face",
            &|f| f.collinear,
            &|i| theirs[i].degenerate,
        ),
        compare("needle / is_needle_triangle_face", &|f| f.needle, &|i| {
            theirs[i].needle
        }),
        compare("cap / is_cap_triangle_face", &|f| f.cap, &|i| theirs[i].cap),
    ];
    Ok(CgalCrossCheck {
        cgal_version: cgal_version(),
        faces: mesh.faces.len(),
        needle_ratio: options.needle_ratio,
        cap_angle_deg: options.cap_angle_deg,
        cap_cos,
        classes,
        exact_fallbacks,
    })
}
