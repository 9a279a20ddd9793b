//! Errors of the scenes crate. Every variant names the file concerned, last.

use std::path::PathBuf;

/// Errors from loading, writing or generating scenes.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file could not be read or written.
    #[error(transparent)]
    Io(#[from] rpf_core::fsio::IoError),
    /// A required file does not exist.
    /// A command would have replaced a scene it did not generate.
    #[error(
        "refusing to replace {}: it holds a scene the house generator did not make ({reason}); move it away or generate into another directory",
        path.display()
    )]
    Foreign {
        /// The scene directory.
        path: std::path::PathBuf,
        /// Why it is not a generated house.
        reason: String,
    },
    #[error("missing {what}: {}", path.display())]
    MissingFile {
        /// What the file is (sidecar, OBJ file, MTL file, texture).
        what: String,
        /// The path that was looked for.
        path: PathBuf,
    },
    /// The sidecar is malformed or inconsistent.
    #[error("invalid scene sidecar: {message}: {}", path.display())]
    Sidecar {
        /// What is wrong.
        message: String,
        /// The sidecar file.
        path: PathBuf,
    },
    /// The OBJ file is malformed. (Without a known line the message just
    /// leaves the line out, hence the empty default.)
    #[error("malformed OBJ{}: {message}: {}", line.map(|l| format!(" at line {l}")).unwrap_or_default(), path.display())]
    MalformedObj {
        /// What is wrong.
        message: String,
        /// 1-based line, when known.
        line: Option<usize>,
        /// The OBJ file.
        path: PathBuf,
    },
    /// An MTL file is malformed.
    #[error("malformed MTL: {message}: {}", path.display())]
    MalformedMtl {
        /// What is wrong.
        message: String,
        /// The MTL file.
        path: PathBuf,
    },
    /// A texture is missing or cannot be decoded.
    #[error("bad texture of material {material:?}: {message}: {}", path.display())]
    Texture {
        /// The material that references it.
        material: String,
        /// What is wrong.
        message: String,
        /// The texture file.
        path: PathBuf,
    },
    /// Geometry is not finite or degenerate.
    #[error("bad geometry in object {object:?}: {message}: {}", path.display())]
    Geometry {
        /// The OBJ object.
        object: String,
        /// What is wrong.
        message: String,
        /// The OBJ file.
        path: PathBuf,
    },
    /// The scene has no triangles.
    #[error("empty scene: the OBJ file holds no faces: {}", path.display())]
    Empty {
        /// The OBJ file.
        path: PathBuf,
    },
    /// Objects named in the sidecar are absent from the OBJ file.
    #[error("objects listed as removable are absent from the OBJ file: {}: {}", names.join(", "), path.display())]
    MissingObjects {
        /// The absent names.
        names: Vec<String>,
        /// The sidecar file.
        path: PathBuf,
    },
    /// `rpf scenes init` cannot propose a sidecar for a directory.
    #[error("cannot write a scene sidecar: {message}: {}", path.display())]
    Init {
        /// The scene directory or file concerned.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A furniture catalog ([`crate::house::Catalog`]) could not be read.
    #[error("furniture catalog {}: {message}", path.display())]
    Catalog {
        /// The catalog directory or the file at fault.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A procedurally generated house failed its own checks.
    #[error("house generation failed for seed {seed}: {message}")]
    Generation {
        /// The house seed.
        seed: u64,
        /// What failed.
        message: String,
    },
    /// A file operation of `rpf_core::fsio` failed (I/O, or a file whose
    /// content does not have the expected hash).
    #[error(transparent)]
    Fs(#[from] rpf_core::fsio::FsError),
}

impl SceneError {
    pub(crate) fn io(
        op: &'static str,
        path: impl Into<PathBuf>,
    ) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| SceneError::Io(rpf_core::fsio::IoError { op, path, source })
    }
}
