//! rpf eval stage.
