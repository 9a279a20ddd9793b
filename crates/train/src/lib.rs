//! rpf train stage.
