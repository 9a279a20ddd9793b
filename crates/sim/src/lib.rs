//! rpf sim stage.
