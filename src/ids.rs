//! Identifier newtypes, numbered as COLMAP numbers them (ids start at 1).

use serde::{Deserialize, Serialize};

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident, $repr:ty) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        pub struct $name(pub $repr);

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                self.0.fmt(f)
            }
        }
    };
}

id_type!(
    /// A camera (intrinsics) id, `camera_id` in COLMAP.
    CameraId,
    u32
);
id_type!(
    /// An image id, `image_id` in COLMAP.
    ImageId,
    u32
);
id_type!(
    /// A 3D point id, `point3D_id` in COLMAP.
    Point3DId,
    u64
);
