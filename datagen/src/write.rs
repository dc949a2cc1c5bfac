//! Writing the dataset files: PNG images, NumPy `.npy` arrays and CSV tables, each written to a
//! temporary name and renamed, so an interrupted run never leaves a half-written file that looks
//! whole.

use std::fs;
use std::io::{self, Write};
use std::path::Path;

fn write_atomically(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let tmp = path.with_extension("part");
    fs::write(&tmp, bytes)?;
    fs::rename(&tmp, path)
}

/// An RGB8 image (stride 3 * width) as a PNG file.
pub fn png_rgb(path: &Path, rgb: &[u8], width: u32, height: u32) -> io::Result<()> {
    let mut bytes = Vec::with_capacity(rgb.len() / 2);
    {
        let mut encoder = png::Encoder::new(&mut bytes, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Fast);
        let mut writer = encoder.write_header().map_err(io::Error::other)?;
        writer.write_image_data(rgb).map_err(io::Error::other)?;
    }
    write_atomically(path, &bytes)
}

/// A little-endian float32 array of `shape` in NumPy's `.npy` format, version 1.0.
pub fn npy_f32(path: &Path, shape: &[usize], data: &[f32]) -> io::Result<()> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_text = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_text}, }}");
    // Magic (6) + version (2) + length (2) + header + '\n' padded to a multiple of 64.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + data.len() * 4);
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    write_atomically(path, &bytes)
}

/// A CSV table: the header line, then one line per row (rows are already formatted fields).
pub fn csv(path: &Path, header: &str, rows: &[String]) -> io::Result<()> {
    let mut bytes = Vec::new();
    writeln!(bytes, "{header}")?;
    for row in rows {
        writeln!(bytes, "{row}")?;
    }
    write_atomically(path, &bytes)
}

/// A text file (the manifest).
pub fn text(path: &Path, body: &str) -> io::Result<()> {
    write_atomically(path, body.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_aligned_and_holds_the_shape() {
        let dir = test_support::temp_dir("datagen_npy");
        let path = dir.path().join("k.npy");
        npy_f32(
            &path,
            &[4, 2],
            &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, f32::NAN, 8.0],
        )
        .unwrap();
        let bytes = fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + len) % 64, 0, "data starts on a 64-byte boundary");
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        assert!(header.contains("'shape': (4, 2)"), "{header}");
        assert_eq!(bytes.len(), 10 + len + 32);
        let last = f32::from_le_bytes(bytes[bytes.len() - 4..].try_into().unwrap());
        assert_eq!(last, 8.0);
    }
}
