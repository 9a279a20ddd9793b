//! rpf datagen stage.
