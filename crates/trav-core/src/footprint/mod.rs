//! Footprint supervision (TARTS §3.5.1–3.5.2): the camera, the ground area
//! the robot swept, its projection into a past view, the choice of that
//! view, and the step from the pixel mask to the patch grid.
//!
//! Conventions (shared with the online adapter):
//!
//! * **World frame**: z up, the ground is z = 0, metres.
//! * **Base pose** `(x, y, yaw)`: yaw about +z, 0 = facing +x; base frame x
//!   forward, y left, z up, origin on the ground between the wheels.
//! * **Camera optical frame**: x right, y down, z forward (OpenCV/ROS).
//! * **`T_world_camera`** takes camera coordinates to world coordinates,
//!   `T_world_camera = T_world_base(pose) · T_base_camera`.
//! * **Pixels**: `(u, v)` = (column, row), centres at integer coordinates; a
//!   pixel is in a mask when its centre is inside the projected footprint.
//!
//! Modules, in the order data flows through them: [`camera`] (lens models),
//! [`rigid`] (checked transforms), [`shape`] (footprint polygons and sample
//! points), [`clip`] and [`raster`] (geometry kernels), [`projection`]
//! (mask and visible fraction), [`viewpoint`] (choosing the past view),
//! [`patch_grid`] (mask → patch grid, masked mean).

pub mod camera;
pub mod clip;
pub mod patch_grid;
pub mod projection;
pub mod raster;
pub mod rigid;
pub mod shape;
pub mod viewpoint;

pub use camera::{Camera, LensModel};
pub use rigid::RigidTransform;
