//! Camera frames: decoding (JPEG, PNG) to grey, and the road-plane warp of a frame to another
//! viewpoint (the image-level counterfactual of the DRP evaluation: every pixel below the
//! horizon is a road point; seen from the new pose it is re-projected into the old frame and
//! sampled there).

use crate::PerceiveError;
use alc_core::Limits;
use alc_world::Camera;

/// A grey-scale frame, row-major.
pub use alc_core::GrayFrame as GrayImage;

fn at(img: &GrayImage, u: i64, v: i64) -> f64 {
    let u = u.clamp(0, i64::from(img.width) - 1) as usize;
    let v = v.clamp(0, i64::from(img.height) - 1) as usize;
    f64::from(img.pixels[v * img.width as usize + u])
}

/// Bilinear sample at continuous pixel coordinates (pixel centres at +0.5), edges clamped.
pub fn sample(img: &GrayImage, u: f64, v: f64) -> f64 {
    let (x, y) = (u - 0.5, v - 0.5);
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let a = at(img, x0, y0) * (1.0 - fx) + at(img, x0 + 1, y0) * fx;
    let b = at(img, x0, y0 + 1) * (1.0 - fx) + at(img, x0 + 1, y0 + 1) * fx;
    a * (1.0 - fy) + b * fy
}

fn to_gray(pixels: &[u8], channels: usize) -> Vec<u8> {
    match channels {
        1 => pixels.to_vec(),
        2 => pixels.chunks_exact(2).map(|p| p[0]).collect(),
        _ => pixels
            .chunks_exact(channels)
            .map(|p| (0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2])).round() as u8)
            .collect(),
    }
}

/// Refuses a frame whose header claims more than `limits.max_image_side` or
/// `limits.max_image_pixels`, before its pixels are allocated.
fn check_dimensions(format: &'static str, width: u32, height: u32, limits: &Limits) -> Result<(), PerceiveError> {
    let side = width.max(height);
    let pixels = u64::from(width) * u64::from(height);
    if side > limits.max_image_side || pixels > limits.max_image_pixels {
        return Err(PerceiveError::TooLarge {
            format,
            why: format!(
                "the header claims {width}×{height} pixels; limits.max_image_side allows {} per side and limits.max_image_pixels {} in all",
                limits.max_image_side, limits.max_image_pixels
            ),
        });
    }
    Ok(())
}

/// Decodes a compressed frame (`format` as in `sensor_msgs/CompressedImage`: contains `jpeg` or
/// `png`; otherwise the bytes' magic decides), refusing frames larger than `limits` allow.
pub fn decode(format: &str, data: &[u8], limits: &Limits) -> Result<GrayImage, PerceiveError> {
    let f = format.to_ascii_lowercase();
    let png = f.contains("png") || data.starts_with(b"\x89PNG");
    let jpeg = f.contains("jpeg") || f.contains("jpg") || data.starts_with(&[0xFF, 0xD8]);
    if png {
        let decoding = |e: png::DecodingError| PerceiveError::Decode { format: "PNG", source: Box::new(e) };
        // The dimensions from the IHDR chunk (always first) before the decoder sees the frame.
        if data.len() >= 24 && &data[12..16] == b"IHDR" {
            let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
            check_dimensions("PNG", be(&data[16..20]), be(&data[20..24]), limits)?;
        }
        // The png crate's own allocation bound, and the dimensions again after its header read.
        let bytes = usize::try_from(limits.max_image_pixels.saturating_mul(8)).unwrap_or(usize::MAX);
        let decoder = png::Decoder::new_with_limits(std::io::Cursor::new(data), png::Limits { bytes });
        let mut reader = decoder.read_info().map_err(decoding)?;
        let (w, h) = (reader.info().width, reader.info().height);
        check_dimensions("PNG", w, h, limits)?;
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| PerceiveError::Unsupported { format: "PNG", why: "the image is too large".into() })?;
        let mut buf = vec![0; size];
        let info = reader.next_frame(&mut buf).map_err(decoding)?;
        if info.bit_depth != png::BitDepth::Eight {
            return Err(PerceiveError::Unsupported {
                format: "PNG",
                why: format!("{:?}-bit frames are not supported (8-bit grey or colour)", info.bit_depth),
            });
        }
        let channels = info.color_type.samples();
        return Ok(GrayImage {
            width: info.width,
            height: info.height,
            pixels: to_gray(&buf[..info.buffer_size()], channels),
        });
    }
    if jpeg {
        let mut d = jpeg_decoder::Decoder::new(data);
        d.read_info().map_err(|e| PerceiveError::Decode { format: "JPEG", source: Box::new(e) })?;
        let info = d.info().ok_or_else(|| PerceiveError::Unsupported { format: "JPEG", why: "no header".into() })?;
        check_dimensions("JPEG", u32::from(info.width), u32::from(info.height), limits)?;
        d.set_max_decoding_buffer_size(
            usize::try_from(limits.max_image_pixels.saturating_mul(4)).unwrap_or(usize::MAX),
        );
        let pixels = d.decode().map_err(|e| PerceiveError::Decode { format: "JPEG", source: Box::new(e) })?;
        let info = d.info().ok_or_else(|| PerceiveError::Unsupported { format: "JPEG", why: "no header".into() })?;
        let channels = match info.pixel_format {
            jpeg_decoder::PixelFormat::L8 => 1,
            jpeg_decoder::PixelFormat::RGB24 => 3,
            other => {
                return Err(PerceiveError::Unsupported {
                    format: "JPEG",
                    why: format!("pixel format {other:?} is not supported"),
                });
            }
        };
        return Ok(GrayImage {
            width: u32::from(info.width),
            height: u32::from(info.height),
            pixels: to_gray(&pixels, channels),
        });
    }
    Err(PerceiveError::Unsupported {
        format: "camera",
        why: format!("unknown image format `{format}` (JPEG and PNG are supported)"),
    })
}

/// The frame `img` (seen from the logged camera) as it would look from a camera displaced by
/// `dx` forward, `dy` left and rotated by `dyaw` (rad, counter-clockwise) in the logged
/// camera's frame. Road points are re-projected exactly; above the horizon the frame is kept.
pub fn warp(img: &GrayImage, cam: &Camera, dx: f64, dy: f64, dyaw: f64) -> GrayImage {
    let (s, c) = dyaw.sin_cos();
    let mut out = Vec::with_capacity(img.pixels.len());
    for v in 0..img.height {
        for u in 0..img.width {
            let (uf, vf) = (f64::from(u) + 0.5, f64::from(v) + 0.5);
            let value = match cam.ground_point(uf, vf, f64::INFINITY) {
                Some((x1, y1)) => {
                    let (x0, y0) = (dx + x1 * c - y1 * s, dy + x1 * s + y1 * c);
                    match cam.project(x0, y0) {
                        Some((u0, v0)) => sample(img, u0, v0),
                        None => sample(img, uf, f64::from(img.height) - 0.5),
                    }
                }
                None => sample(img, uf, vf),
            };
            out.push(value.round().clamp(0.0, 255.0) as u8);
        }
    }
    GrayImage { width: img.width, height: img.height, pixels: out }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::default()
    }

    /// A JPEG header (SOI, a quantisation table, SOF0) claiming `w`×`h` grey pixels, no scan.
    fn jpeg_header(w: u16, h: u16) -> Vec<u8> {
        let mut j = vec![0xFF, 0xD8, 0xFF, 0xDB, 0x00, 0x43, 0x00];
        j.extend([1u8; 64]);
        j.extend([0xFF, 0xC0, 0x00, 0x0B, 0x08]);
        j.extend(h.to_be_bytes());
        j.extend(w.to_be_bytes());
        j.extend([0x01, 0x01, 0x11, 0x00]);
        j
    }

    /// A PNG (signature, IHDR claiming `w`×`h` RGBA pixels, an IDAT of a few bytes, IEND).
    fn png_header(w: u32, h: u32) -> Vec<u8> {
        fn chunk(kind: &[u8], data: &[u8]) -> Vec<u8> {
            let mut body = kind.to_vec();
            body.extend(data);
            // CRC-32 (PNG), bitwise.
            let mut c = 0xFFFF_FFFFu32;
            for &b in &body {
                c ^= u32::from(b);
                for _ in 0..8 {
                    c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
                }
            }
            let mut out = (data.len() as u32).to_be_bytes().to_vec();
            out.extend(body);
            out.extend((!c).to_be_bytes());
            out
        }
        let mut ihdr = w.to_be_bytes().to_vec();
        ihdr.extend(h.to_be_bytes());
        ihdr.extend([8, 6, 0, 0, 0]);
        let mut p = b"\x89PNG\r\n\x1a\n".to_vec();
        p.extend(chunk(b"IHDR", &ihdr));
        p.extend(chunk(b"IDAT", &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]));
        p.extend(chunk(b"IEND", &[]));
        p
    }

    #[test]
    fn frames_claiming_huge_dimensions_are_refused_from_their_headers() {
        for (format, data) in
            [("jpeg", jpeg_header(65535, 65535)), ("png", png_header(65535, 65535)), ("png", png_header(1 << 30, 2))]
        {
            match decode(format, &data, &Limits::DEFAULT) {
                Err(PerceiveError::TooLarge { why, .. }) => {
                    assert!(why.contains("limits.max_image_side allows 16384"), "{why}")
                }
                other => panic!("{format}: {other:?}"),
            }
        }
        // Within the limits the same headers are decoded as far as they go (no scan: an error,
        // not a limit).
        assert!(!matches!(decode("jpeg", &jpeg_header(64, 48), &Limits::DEFAULT), Err(PerceiveError::TooLarge { .. })));
        assert!(!matches!(decode("png", &png_header(64, 48), &Limits::DEFAULT), Err(PerceiveError::TooLarge { .. })));
    }

    #[test]
    fn a_zero_warp_is_the_identity_and_a_lateral_shift_moves_road_marks() {
        // A bright vertical road stripe along y = -1.8 (the right line), rendered by the camera model.
        let c = cam();
        let (w, h) = (160u32, 80u32);
        let paint = |dy: f64| -> GrayImage {
            let mut px = Vec::new();
            for v in 0..h {
                for u in 0..w {
                    let g = match c.ground_point(f64::from(u) + 0.5, f64::from(v) + 0.5, f64::INFINITY) {
                        Some((_, y)) if (y - (-1.8 - dy)).abs() < 0.15 => 220u8,
                        Some(_) => 60,
                        None => 180,
                    };
                    px.push(g);
                }
            }
            GrayImage { width: w, height: h, pixels: px }
        };
        let img = paint(0.0);
        assert_eq!(warp(&img, &c, 0.0, 0.0, 0.0), img);
        // Moving the camera 0.5 m left puts the line 0.5 m further right.
        let moved = warp(&img, &c, 0.0, 0.5, 0.0);
        let want = paint(0.5);
        let differ =
            moved.pixels.iter().zip(&want.pixels).filter(|(a, b)| (i32::from(**a) - i32::from(**b)).abs() > 80).count();
        assert!(differ < 60, "{differ} pixels differ");
    }

    #[test]
    fn png_and_jpeg_decode_to_grey() {
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, 4, 2);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().expect("header");
            w.write_image_data(&[255, 255, 255, 0, 0, 0, 255, 0, 0, 0, 255, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4])
                .expect("data");
        }
        let g = decode("png", &bytes, &Limits::DEFAULT).expect("decodes");
        assert_eq!((g.width, g.height), (4, 2));
        assert_eq!(g.pixels[..3], [255, 0, 76]);
        assert!(matches!(decode("bmp", b"BM....", &Limits::DEFAULT), Err(PerceiveError::Unsupported { .. })));
        let err = decode("jpeg", b"\xFF\xD8garbage", &Limits::DEFAULT).expect_err("not a JPEG");
        assert!(matches!(err, PerceiveError::Decode { format: "JPEG", .. }), "{err:?}");
        assert!(std::error::Error::source(&err).is_some(), "the decoder's error is chained");
    }
}
