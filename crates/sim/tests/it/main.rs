//! Integration tests of rpf-sim: one test binary, one module per topic.

mod common;
mod episodes;
mod expert;
mod geodesic;
mod metrics;
mod noise;
mod open_house;
