//! Write the open-plan test house (a floor-plan export with doors to the
//! outside, a stairwell hole and a terrace) to a directory, without a
//! sidecar, to try `rpf scenes init` on:
//! `cargo run --release --example write_open_house -p rpf-scenes -- DIR`.

fn main() -> std::io::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "open-house".into());
    rpf_scenes::testing::write_open_house(std::path::Path::new(&dir), "open-house", false)
}
