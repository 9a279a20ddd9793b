//! rpf model stage.
