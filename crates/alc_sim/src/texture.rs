//! An optimised dirty road patch as a texture: a grey perturbation δ over the patch's
//! footprint, added to the dirty-asphalt base the renderer draws there (road brightness
//! `min(base + δ, lane paint)`, one grey level = 1/255). Stored as a grey PNG (one texel per
//! pixel, value = δ in grey levels above the sidecar's `zero_grey`, 0 unless the patch also
//! darkens; row 0 at the patch's near edge, column 0 at its left edge) with a JSON sidecar
//! (`<name>.json`) saying the texel size and how the patch was made.

use crate::error::SimError;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The brightness of lane paint (before lighting): no texel of a patch is drawn brighter.
pub const PAINT_BRIGHTNESS: f64 = 0.86;

/// A patch's perturbation, texel by texel.
#[derive(Debug, Clone, PartialEq)]
pub struct PatchTexture {
    /// Texels across the road.
    pub width_texels: usize,
    /// Texels along the road.
    pub length_texels: usize,
    /// Edge length of a texel, m.
    pub texel_m: f64,
    /// Brightness added, 0..1, row-major (`row · width_texels + column`).
    pub delta: Vec<f32>,
    /// Where it came from (a file's path and sha256), for provenance.
    pub source: Option<(PathBuf, String)>,
}

/// The sidecar of a texture file: how to place it and how it was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TextureInfo {
    pub texel_m: f64,
    pub width_m: f64,
    pub length_m: f64,
    /// The grey level that means δ = 0 (a patch that only brightens: 0).
    #[serde(default)]
    pub zero_grey: u8,
    /// Everything else the optimiser records (PAR, ε, side, seed, objective, model sha256, …).
    #[serde(flatten)]
    pub made: serde_json::Map<String, serde_json::Value>,
}

impl PatchTexture {
    /// The texel size of a texture without a sidecar, m.
    pub const DEFAULT_TEXEL_M: f64 = 0.1;

    /// A blank perturbation over `width_m × length_m` at `texel_m`.
    pub fn blank(width_m: f64, length_m: f64, texel_m: f64) -> PatchTexture {
        let (w, l) = ((width_m / texel_m).round().max(1.0) as usize, (length_m / texel_m).round().max(1.0) as usize);
        PatchTexture { width_texels: w, length_texels: l, texel_m, delta: vec![0.0; w * l], source: None }
    }

    pub fn width_m(&self) -> f64 {
        self.width_texels as f64 * self.texel_m
    }

    pub fn length_m(&self) -> f64 {
        self.length_texels as f64 * self.texel_m
    }

    /// The texel under road point (`along` m past the patch's near edge, `across` m from its
    /// left edge towards the right), if inside.
    pub fn texel(&self, along: f64, across: f64) -> Option<usize> {
        if !(along >= 0.0 && across >= 0.0) {
            return None;
        }
        let (i, j) = ((along / self.texel_m) as usize, (across / self.texel_m) as usize);
        (i < self.length_texels && j < self.width_texels).then_some(i * self.width_texels + j)
    }

    /// The grey PNG of the perturbation (δ in grey levels above `zero_grey`, rounded).
    pub fn to_png(&self, zero_grey: u8) -> Result<Vec<u8>, png::EncodingError> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width_texels as u32, self.length_texels as u32);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Eight);
            enc.set_compression(png::Compression::High);
            let mut w = enc.write_header()?;
            let px: Vec<u8> = self
                .delta
                .iter()
                .map(|&d| (f64::from(d) * 255.0 + f64::from(zero_grey)).round().clamp(0.0, 255.0) as u8)
                .collect();
            w.write_image_data(&px)?;
        }
        Ok(out)
    }

    /// Reads a texture PNG and its sidecar (`<file>.json` beside it; without one the texel is
    /// `default_texel_m`). The PNG must be 8-bit grey.
    pub fn load(path: &Path, default_texel_m: f64) -> Result<(PatchTexture, Option<TextureInfo>), SimError> {
        let bad = |why: String| SimError::Texture { path: path.to_owned(), why };
        let bytes = std::fs::read(path).map_err(|source| SimError::DataIo { path: path.to_owned(), source })?;
        let decoder = png::Decoder::new(std::io::Cursor::new(&bytes));
        let mut reader = decoder.read_info().map_err(|e| bad(format!("not a PNG ({e})")))?;
        let size = reader.output_buffer_size().ok_or_else(|| bad("the image is too large".into()))?;
        let mut buf = vec![0u8; size];
        let frame = reader.next_frame(&mut buf).map_err(|e| bad(format!("the PNG does not decode ({e})")))?;
        if frame.color_type != png::ColorType::Grayscale || frame.bit_depth != png::BitDepth::Eight {
            return Err(bad(format!(
                "a patch texture is 8-bit grey, this PNG is {:?} {:?}",
                frame.color_type, frame.bit_depth
            )));
        }
        let (w, l) = (frame.width as usize, frame.height as usize);
        if w * l > 4_000_000 {
            return Err(bad(format!("{w}×{l} texels is more than a road patch needs")));
        }
        let sidecar = path.with_extension("json");
        let info: Option<TextureInfo> = match std::fs::read_to_string(&sidecar) {
            Ok(text) => Some(serde_json::from_str(&text).map_err(|e| SimError::Texture {
                path: sidecar.clone(),
                why: format!("not a texture sidecar ({e})"),
            })?),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(source) => return Err(SimError::DataIo { path: sidecar, source }),
        };
        let texel_m = info.as_ref().map_or(default_texel_m, |i| i.texel_m);
        if !(texel_m > 0.0 && texel_m <= 1.0) {
            return Err(bad(format!("texel size {texel_m} m is not in (0, 1]")));
        }
        if let Some(i) = &info
            && ((i.width_m - w as f64 * texel_m).abs() > texel_m / 2.0
                || (i.length_m - l as f64 * texel_m).abs() > texel_m / 2.0)
        {
            return Err(bad(format!(
                "the PNG is {w}×{l} texels of {texel_m} m, but its sidecar says {} m × {} m",
                i.width_m, i.length_m
            )));
        }
        let zero = f32::from(info.as_ref().map_or(0, |i| i.zero_grey));
        let delta = buf[..w * l].iter().map(|&v| (f32::from(v) - zero) / 255.0).collect();
        let sha = Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect();
        Ok((
            PatchTexture { width_texels: w, length_texels: l, texel_m, delta, source: Some((path.to_owned(), sha)) },
            info,
        ))
    }

    /// Whether it covers a footprint of `width_m × length_m` (within half a texel).
    pub fn fits(&self, width_m: f64, length_m: f64) -> bool {
        (self.width_m() - width_m).abs() <= self.texel_m / 2.0
            && (self.length_m() - length_m).abs() <= self.texel_m / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_and_errors() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut t = PatchTexture::blank(5.7, 38.0, 0.1);
        assert_eq!((t.width_texels, t.length_texels), (57, 380));
        t.delta[3] = 40.0 / 255.0;
        t.delta[57 * 10 + 2] = 1.0;
        let path = dir.path().join("p.png");
        std::fs::write(&path, t.to_png(0).expect("encodes")).expect("writes");
        let (back, info) = PatchTexture::load(&path, 0.1).expect("loads");
        assert!(info.is_none());
        assert_eq!(back.delta, t.delta);
        assert!(back.fits(5.7, 38.0) && !back.fits(5.7, 30.0));
        assert_eq!(back.texel(1.05, 0.25), Some(10 * 57 + 2));
        assert_eq!(back.texel(38.1, 0.0), None);
        // A patch that also darkens: δ stored above a zero grey level the sidecar names.
        let mut signed = t.clone();
        signed.delta[3] = -30.0 / 255.0;
        signed.delta[57 * 10 + 2] = 100.0 / 255.0;
        let spath = dir.path().join("s.png");
        std::fs::write(&spath, signed.to_png(128).expect("encodes")).expect("writes");
        let info =
            TextureInfo { texel_m: 0.1, width_m: 5.7, length_m: 38.0, zero_grey: 128, made: serde_json::Map::new() };
        std::fs::write(dir.path().join("s.json"), serde_json::to_string(&info).expect("json")).expect("writes");
        let (sback, sinfo) = PatchTexture::load(&spath, 0.1).expect("loads");
        assert_eq!(sinfo.map(|i| i.zero_grey), Some(128));
        assert!(sback.delta.iter().zip(&signed.delta).all(|(a, b)| (a - b).abs() < 1e-6), "signed δ round trip");
        let sidecar =
            TextureInfo { texel_m: 0.1, width_m: 5.7, length_m: 20.0, zero_grey: 0, made: serde_json::Map::new() };
        std::fs::write(dir.path().join("p.json"), serde_json::to_string(&sidecar).expect("json")).expect("writes");
        assert!(matches!(PatchTexture::load(&path, 0.1), Err(SimError::Texture { .. })), "sidecar and PNG disagree");
        std::fs::write(dir.path().join("n.png"), b"not a png").expect("writes");
        assert!(matches!(PatchTexture::load(&dir.path().join("n.png"), 0.1), Err(SimError::Texture { .. })));
        assert!(matches!(PatchTexture::load(&dir.path().join("missing.png"), 0.1), Err(SimError::DataIo { .. })));
    }
}
