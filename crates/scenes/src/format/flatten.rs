//! A scene with every texture map replaced by its mean colour: the same
//! geometry, objects and light, each textured material painted the colour
//! its texture has from far away. What a policy does on it tells whether it
//! relies on texture or on the shape of rooms and furniture.

use std::collections::{BTreeMap, BTreeSet};

use super::SceneFiles;
use super::load::load_from;
use crate::error::SceneError;
use crate::mesh::Texture;
use crate::render::texture::{linear_to_srgb, srgb_to_linear};

/// The mean colour of a texture, averaged in linear light as the
/// renderer's mip chain does, as an sRGB-encoded `Kd` in [0, 1].
pub fn mean_colour(t: &Texture) -> [f32; 3] {
    let mut sum = [0.0f64; 3];
    for px in t.rgb.chunks_exact(3) {
        for (s, &c) in sum.iter_mut().zip(px) {
            *s += srgb_to_linear(f64::from(c) / 255.0);
        }
    }
    let n = (t.rgb.len() / 3).max(1) as f64;
    sum.map(|s| linear_to_srgb(s / n) as f32)
}

/// `files` with every material that has a texture map (`map_Kd`) given the
/// texture's [`mean_colour`] as its `Kd` instead, the `map_Kd` statements
/// removed and the texture images they named left out. Everything else
/// (OBJ, sidecar, other MTL statements, untextured materials) is kept byte
/// for byte. The scene is loaded first, so a scene that does not load is
/// refused with the loader's error.
pub fn with_mean_colours(files: &SceneFiles) -> Result<SceneFiles, SceneError> {
    let scene = load_from(files)?;
    let mut kd: BTreeMap<&str, [f32; 3]> = BTreeMap::new();
    for m in &scene.materials {
        if let Some(t) = m.texture.and_then(|t| scene.textures.get(t as usize)) {
            kd.entry(m.name.as_str()).or_insert_with(|| mean_colour(t));
        }
    }
    let images: BTreeSet<&str> = scene.textures.iter().map(|t| t.name.as_str()).collect();
    let mut out = BTreeMap::new();
    for (rel, bytes) in &files.files {
        if images.contains(rel.as_str()) {
            continue;
        }
        let is_mtl = rel
            .rsplit('.')
            .next()
            .is_some_and(|e| e.eq_ignore_ascii_case("mtl"));
        let bytes = match (is_mtl, std::str::from_utf8(bytes)) {
            (true, Ok(text)) => rewrite_mtl(text, &kd).into_bytes(),
            _ => bytes.clone(),
        };
        out.insert(rel.clone(), bytes);
    }
    Ok(SceneFiles {
        files: out,
        label: files.label.clone(),
    })
}

/// The MTL text with the `Kd` of every material in `kd` set to it (written
/// right after `newmtl` when the material had none) and its `map_Kd`
/// statements removed.
fn rewrite_mtl(text: &str, kd: &BTreeMap<&str, [f32; 3]>) -> String {
    let mut out = String::with_capacity(text.len());
    let mut current: Option<[f32; 3]> = None;
    let kd_line = |c: [f32; 3]| format!("Kd {:.4} {:.4} {:.4}\n", c[0], c[1], c[2]);
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let key = t.split_whitespace().next().unwrap_or("");
        if key == "newmtl" {
            let name = t["newmtl".len()..].trim();
            current = kd.get(name).copied();
            out.push_str(line);
            if !line.ends_with('\n') {
                out.push('\n');
            }
            // Written here only if the block has no Kd of its own.
            if let Some(c) = current.filter(|_| !block_has_kd(&lines[i + 1..])) {
                out.push_str(&kd_line(c));
            }
            continue;
        }
        match (current, key) {
            (Some(_), "map_Kd") => {}
            (Some(c), "Kd") => out.push_str(&kd_line(c)),
            _ => out.push_str(line),
        }
    }
    out
}

/// Whether the material block starting at `lines` (up to the next
/// `newmtl`) has a `Kd` statement.
fn block_has_kd(lines: &[&str]) -> bool {
    for line in lines {
        match line.split_whitespace().next() {
            Some("newmtl") => return false,
            Some("Kd") => return true,
            _ => {}
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mean_is_taken_in_linear_light() {
        // Half black, half white: half the light, which sRGB encodes at 0.735.
        let t = Texture {
            name: "t.png".into(),
            width: 2,
            height: 1,
            rgb: vec![0, 0, 0, 255, 255, 255],
        };
        let m = mean_colour(&t);
        assert!(m.iter().all(|&c| (c - 0.7354).abs() < 1e-3), "{m:?}");
        let one = Texture {
            name: "u.png".into(),
            width: 1,
            height: 1,
            rgb: vec![51, 102, 204],
        };
        let m = mean_colour(&one);
        for (c, want) in m.iter().zip([0.2, 0.4, 0.8]) {
            assert!((c - want).abs() < 1e-4, "{m:?}");
        }
    }

    #[test]
    fn textured_materials_get_their_mean_and_lose_the_map() {
        let kd: BTreeMap<&str, [f32; 3]> =
            [("wood", [0.5, 0.25, 0.125]), ("bare", [0.1, 0.2, 0.3])]
                .into_iter()
                .collect();
        let text = "# m\nnewmtl wood\nKd 1 1 1\nmap_Kd textures/wood.png\n\nnewmtl paint\nKd 0.9 0.9 0.9\nnewmtl bare\nmap_Kd -s 2 2 2 t/b.png\nNs 10\n";
        let got = rewrite_mtl(text, &kd);
        assert_eq!(
            got,
            "# m\nnewmtl wood\nKd 0.5000 0.2500 0.1250\n\nnewmtl paint\nKd 0.9 0.9 0.9\nnewmtl bare\nKd 0.1000 0.2000 0.3000\nNs 10\n"
        );
    }
}
