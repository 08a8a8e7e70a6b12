//! The crate's error type: every way the renderer refuses its input, naming what is wrong.

use thiserror::Error;

/// Every way a render, a shading or a helper can refuse its input.
///
/// Mesh errors name the mesh by its position in the `meshes` slice and by its object id, and
/// the face or vertex by its index within that mesh.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RenderError {
    /// A camera parameter is not finite, or a focal length is not positive.
    #[error("camera: {field} = {value} is invalid ({reason})")]
    InvalidCamera {
        /// The parameter (`fx`, `fy`, `cx` or `cy`).
        field: &'static str,
        /// Its value.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },

    /// The camera's image size is zero or larger than [`crate::MAX_IMAGE_SIDE`].
    #[error("camera: image size {width}x{height} is invalid ({reason})")]
    InvalidImageSize {
        /// Image width in pixels.
        width: usize,
        /// Image height in pixels.
        height: usize,
        /// Why it is refused.
        reason: &'static str,
    },

    /// A face refers to a vertex the mesh does not have.
    #[error(
        "mesh {mesh} (object {object}): face {face} refers to vertex {vertex}, \
         but the mesh has {vertex_count} vertices"
    )]
    FaceIndexOutOfRange {
        /// Position of the mesh in the `meshes` slice.
        mesh: usize,
        /// The mesh's object id.
        object: u32,
        /// Face index within the mesh.
        face: usize,
        /// The offending vertex index.
        vertex: u32,
        /// How many vertices the mesh has.
        vertex_count: usize,
    },

    /// A vertex coordinate is NaN or infinite.
    #[error("mesh {mesh} (object {object}): vertex {vertex} is not finite ({value:?})")]
    NonFiniteVertex {
        /// Position of the mesh in the `meshes` slice.
        mesh: usize,
        /// The mesh's object id.
        object: u32,
        /// Vertex index within the mesh.
        vertex: usize,
        /// The vertex.
        value: [f64; 3],
    },

    /// A mesh uses the object id `u32::MAX`, which marks pixels with no surface.
    #[error("mesh {mesh}: object id {object} is reserved for pixels with no surface")]
    ReservedObjectId {
        /// Position of the mesh in the `meshes` slice.
        mesh: usize,
        /// The reserved id.
        object: u32,
    },

    /// More meshes, or more faces in one mesh, than a `u32` index can name.
    #[error("{what}: {count} items exceed the u32 index range")]
    TooMany {
        /// What is counted (meshes, or the faces of a mesh).
        what: String,
        /// How many there are.
        count: usize,
    },

    /// A numeric option or argument is out of its range.
    #[error("{name} = {value} is invalid ({reason})")]
    InvalidParameter {
        /// The option or argument.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },

    /// Two images (or an image and a camera) that must have the same size do not.
    #[error(
        "{what}: size {found_width}x{found_height} does not match {expected_width}x{expected_height}"
    )]
    SizeMismatch {
        /// What was compared.
        what: &'static str,
        /// Expected width.
        expected_width: usize,
        /// Expected height.
        expected_height: usize,
        /// Found width.
        found_width: usize,
        /// Found height.
        found_height: usize,
    },

    /// An image or frame buffer does not hold `width × height` (× channels) elements.
    #[error("{what}: buffer holds {len} elements, expected {expected}")]
    BufferLength {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The length its size implies.
        expected: usize,
    },

    /// A depth frame names a mesh or face that the meshes passed along do not have.
    #[error("depth frame pixel {pixel}: {reason}")]
    FrameMeshMismatch {
        /// Row-major pixel index.
        pixel: usize,
        /// What does not match.
        reason: String,
    },

    /// A matrix that must be a rotation is not one.
    #[error("{what}: not a rotation ({reason})")]
    NotARotation {
        /// Which matrix.
        what: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, RenderError>;

/// Fails unless `value` is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(RenderError::InvalidParameter {
            name,
            value,
            reason: "must be finite and positive",
        })
    }
}

/// Fails unless `value` is finite and not negative.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(RenderError::InvalidParameter {
            name,
            value,
            reason: "must be finite and >= 0",
        })
    }
}
